"""bag_recorder: records topics into a crash-safe MCAP rosbag2 bag (thin node over :mod:`.bag_writer`).

* Subscribes with ``raw=True``: messages arrive as the serialized CDR bytes
  the publisher sent and go to the bag unchanged (no deserialize/serialize).
  A callback only appends to the writer's bounded queue; a writer thread does
  all file work, so the recorder never blocks the executor it shares with
  the control loop (in-process) and never makes a publisher wait (its
  subscriptions are KEEP_LAST with a large depth, see :mod:`.bag_qos`).
* Topics: ``topics`` (default: every rig topic of :func:`rig_topics`, the
  audit log ``/rig/audit`` -- who changed what -- and ``/parameter_events``),
  or every discovered topic with ``all_topics``. Rig topics are subscribed at
  once with the QoS the rig publishes them with, so nothing is missed however
  late their publishers appear; other topics when discovery finds them (every
  ``discovery_period_s``). A topic is registered in the bag -- type, RIHS01
  type hash and the offered QoS profiles of its publishers, as the graph
  reports them -- when its publishers are first seen, and keeps that record.
* Metadata (:mod:`.bag_metadata`): the parameters of every node matching
  ``metadata_nodes`` are read through their ``list_parameters`` /
  ``get_parameters`` services as the nodes appear (in-process callers can
  hand them over directly with :meth:`BagRecorderNode.add_node_parameters`),
  with package versions, the seed, the wall-clock start, the rig description
  (``/rig/description``), the excitation program as the generator published
  it (``/excitation/program``) and ``experiment_file``.
* Stopping: Ctrl-C, SIGTERM or the ``~/stop`` service (std_srvs/Trigger)
  end the recording cleanly: the recorder keeps taking, straight from its
  subscriptions, every message published before the stop (judged by the
  middleware's publication timestamps; a recorder that lags behind a busy
  rig may have many still to take), then writes everything queued and
  closes the bag. A second signal skips the wait. rclpy's own signal
  handling is disabled for this (it would shut the context down before the
  delivered messages are taken).
* Pacing (``acknowledge_samples``): every ``ack_every_samples`` samples (and on
  a 20 ms timer) the recorder publishes on ``/rig/sample_ack`` the newest
  sample instant it has taken on every sample topic (both strains and the base
  accelerometer), while its writer queue holds fewer than
  ``ACK_QUEUE_LIMIT`` messages; a lockstep plant with ``pacing_subscribers``
  never runs more than its window ahead of it -- back-pressure for runs with
  no controller in the loop, which would otherwise outrun the recorder.
* ``~/status`` (std_srvs/Trigger) answers with the counters as JSON:
  received (in all and per topic), written, dropped, queue depth, closed
  segments, messages in the open segment, whether a segment is being closed,
  and the latest stamp handled (header timestamps).
* A crash loses at most the open segment (:mod:`.bag_writer`).
"""

from __future__ import annotations

import collections
import dataclasses
import datetime
import functools
import importlib
import json
import signal
import sys
import threading
import time
from typing import Any, Mapping

import rclpy
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import QoSProfile, qos_profile_parameter_events
from rclpy.signals import SignalHandlerOptions
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from tail_common.cdr import HeaderEncoder, decode_stamp
from tail_common.config import param, to_mapping, validate
from tail_common.errors import BagError, ConfigError
from tail_common.files import load_yaml_file
from tail_common.json_documents import decode_document
from tail_common.parameters import TAILS
from tail_common.process_lifetime import exit_with_parent
from tail_common.ros.description import subscribe_rig_description
from tail_common.ros.node_main import freeze_startup_objects, make_executor
from tail_common.ros.parameter_guard import AUDIT_QOS, guard_parameters
from tail_common.ros.parameters import config_from_node, declare_config, refuse_undeclared_overrides
from tail_common.ros.transport import apply_rig_transport
from tail_common.ros.qos import LATCHED_QOS, LOCKSTEP_QOS
from tail_common.topics import (
    AUDIT_TOPIC,
    BASE_ACCEL_TOPIC,
    CBC_POINTS_TOPIC,
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    PROGRAM_SCHEMA,
    PROGRAM_TOPIC,
    PROGRESS_TOPIC,
    RIG_DESCRIPTION_TOPIC,
    SAMPLE_ACK_TOPIC,
    SEGMENTS_TOPIC,
    command_topic,
    power_topic,
    strain_topic,
)

from .metadata import EXPERIMENT_KEY, encode_metadata, experiment_metadata, package_versions, source_revision
from .qos import offered_profile, subscription_qos
from .writer import BAG_METADATA_TOPIC, COMPRESSIONS, TIMESTAMP_MODES, BagWriter, WriterStats

#: Sample acknowledgements wait while the writer thread has this many messages still to write.
ACK_QUEUE_LIMIT = 50_000

__all__ = ["RecorderSettings", "BagRecorderNode", "rig_topics", "message_class", "node_parameters", "spin_until_quiet",
           "main"]


def rig_topics() -> dict[str, tuple[str, QoSProfile]]:
    """The rig's topics with their types and the QoS their publishers offer (ros_io.py and the nodes)."""
    joint_state = "sensor_msgs/msg/JointState"
    topics = {}
    for tail in TAILS:
        topics[strain_topic(tail)] = (joint_state, LOCKSTEP_QOS)
        topics[command_topic(tail)] = (joint_state, LOCKSTEP_QOS)
        topics[power_topic(tail)] = ("geometry_msgs/msg/Vector3Stamped", QoSProfile(depth=10))
    topics[BASE_ACCEL_TOPIC] = ("geometry_msgs/msg/AccelStamped", LOCKSTEP_QOS)
    topics[CLOCK_TOPIC] = ("rosgraph_msgs/msg/Clock", QoSProfile(depth=10))
    topics[RIG_DESCRIPTION_TOPIC] = ("std_msgs/msg/String", LATCHED_QOS)
    topics[SEGMENTS_TOPIC] = ("std_msgs/msg/String", LATCHED_QOS)
    topics[PROGRAM_TOPIC] = ("std_msgs/msg/String", LATCHED_QOS)
    topics[PROGRESS_TOPIC] = ("std_msgs/msg/String", LATCHED_QOS)
    topics[DIAGNOSTICS_TOPIC] = ("diagnostic_msgs/msg/DiagnosticArray", QoSProfile(depth=10))
    topics[CBC_POINTS_TOPIC] = ("std_msgs/msg/String", LATCHED_QOS)
    topics[AUDIT_TOPIC] = ("std_msgs/msg/String", AUDIT_QOS)
    topics["/parameter_events"] = ("rcl_interfaces/msg/ParameterEvent", qos_profile_parameter_events)
    return topics


@dataclasses.dataclass(frozen=True)
class RecorderSettings:
    """Parameters of the recorder node."""

    output: str = param("", description="bag directory to create (must not exist); empty = rosbag2_<UTC time>")
    topics: tuple[str, ...] = param(tuple(rig_topics()), description="topics to record")
    all_topics: bool = param(False, description="record every topic discovered (topics is then ignored)")
    timestamps: str = param("header", description="log time: the message's header stamp (rig time) or receive "
                            "time on the node clock", choices=TIMESTAMP_MODES)
    segment_duration_s: float = param(1.0, description="close a segment after this much bag or wall time (the most "
                                      "a crash can lose)", unit="s", gt=0.0, le=3600.0)
    queue_capacity: int = param(1_000_000, description="messages queued for the writer thread before drops (counted)",
                                ge=1)
    subscription_depth: int = param(10000, description="KEEP_LAST depth of every subscription", ge=1)
    metadata_nodes: tuple[str, ...] = param(("*",), description="nodes whose parameters go into the metadata "
                                            "(fully qualified names; * = every node)")
    experiment_file: str = param("", description="YAML document stored in the metadata (e.g. the experiment file)")
    discovery_period_s: float = param(0.5, description="wall period of topic and node discovery", unit="s", gt=0.0)
    drain_quiet_s: float = param(1.0, description="on a clean stop, a topic that has been quiet this long is "
                                 "complete", unit="s", gt=0.0)
    drain_timeout_s: float = param(10.0, description="on a clean stop, wait at most this long for messages "
                                   "published before it", unit="s", ge=0.0)
    ros_distro: str = param("jazzy", description="ros_distro written to metadata.yaml")
    compression: str = param("none", description="MCAP chunk compression (zstd: smaller files for long recordings, "
                             "at the writer-thread cost bag_throughput.py measures)", choices=COMPRESSIONS)
    acknowledge_samples: bool = param(False, description="publish /rig/sample_ack: the newest sample taken on every "
                                      "sample topic, so that a plant paced by it never outruns the recorder")
    ack_every_samples: int = param(100, description="acknowledge after this many samples (and every 20 ms)", ge=1)

    def __post_init__(self) -> None:
        validate(self)


def message_class(msgtype: str):
    """The Python message class of a type name such as ``sensor_msgs/msg/JointState``."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def node_parameters(node: Node) -> dict[str, Any]:
    """Every parameter of a node as plain Python values (read directly, in-process)."""
    return {name: (list(p.value) if isinstance(p.value, (list, tuple)) else p.value)
            for name, p in sorted(node.get_parameters_by_prefix("").items())}


class _ParameterFetch:
    """Reads one node's parameters through its list/get parameter services, asynchronously."""

    def __init__(self, node: Node, fqn: str, done):
        self.fqn = fqn
        self._done = done
        self._list = node.create_client(ListParameters, f"{fqn}/list_parameters")
        self._get = node.create_client(GetParameters, f"{fqn}/get_parameters")
        self._node = node
        self.state = "waiting"

    def poll(self) -> None:
        if self.state == "waiting" and self._list.service_is_ready() and self._get.service_is_ready():
            self.state = "listing"
            self._list.call_async(ListParameters.Request(depth=ListParameters.Request.DEPTH_RECURSIVE)
                                  ).add_done_callback(self._on_list)

    def _on_list(self, future) -> None:
        if self.state == "destroyed":
            return
        names = sorted(future.result().result.names)
        self.state = "getting"
        self._get.call_async(GetParameters.Request(names=names)).add_done_callback(
            functools.partial(self._on_get, names))

    def _on_get(self, names, future) -> None:
        if self.state == "destroyed":
            return
        values = {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)}
        self.destroy()
        self._done(self.fqn, {n: list(v) if isinstance(v, (list, tuple)) else v for n, v in values.items()},
                   "parameter_services")

    def destroy(self) -> None:
        if self.state != "destroyed":
            self.state = "destroyed"
            self._node.destroy_client(self._list)
            self._node.destroy_client(self._get)


class BagRecorderNode(Node):
    """Records topics into a bag; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__("bag_recorder", **kwargs)
        declare_config(self, "", RecorderSettings(), read_only=True)
        self.settings: RecorderSettings = config_from_node(self, "", RecorderSettings)
        refuse_undeclared_overrides(self)  # (before anything is created on disk)
        s = self.settings
        self._experiment = _load_experiment_file(s.experiment_file) if s.experiment_file else None
        self._program: Mapping | None = None
        self._rig_description: Mapping | None = None
        output = s.output or datetime.datetime.now(datetime.timezone.utc).strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        self.writer = BagWriter(output, timestamps=s.timestamps, segment_duration_s=s.segment_duration_s,
                                queue_capacity=s.queue_capacity, ros_distro=s.ros_distro, compression=s.compression)
        self.path = self.writer.path
        self._packages = package_versions()
        self._revision = source_revision()
        self._nodes: dict[str, dict] = {}
        self._fetches: dict[str, _ParameterFetch] = {}
        self._subs: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._ids: dict[str, int] = {}
        self._counts: collections.Counter = collections.Counter()
        self._refused: set[str] = set()
        self._receive_clock = self.get_clock() if s.timestamps == "receive" else None
        self.stop_requested = False
        self.stop_wall_ns: int | None = None
        self._closing = False
        self._closed_stats: WriterStats | None = None
        self.add_node_parameters(self.get_fully_qualified_name(), node_parameters(self), "direct")

        known = rig_topics()
        for topic in ([] if s.all_topics else s.topics):
            if topic in known:
                self._subscribe(topic, known[topic][0], [known[topic][1]])
        # What the metadata keeps of the rig and the program: the documents as their owners published them.
        self.create_subscription(String, PROGRAM_TOPIC, self._on_program, LATCHED_QOS)
        subscribe_rig_description(self, self._on_rig_description)
        stop = self.create_service(Trigger, "~/stop", self._on_stop)
        self.create_service(Trigger, "~/status", self._on_status)
        self.parameter_audit = guard_parameters(self, [stop])  # (read-only after start; who stopped it, logged)
        self._discover_topics()
        self.create_timer(s.discovery_period_s, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # A write failure (a full disk) is reported at once, not at the stop: ERROR on /diagnostics and in the
        # log, and the recorder stops (its main exits with the error, code 1; record_run stops the run).
        self.write_error: str | None = None
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(0.1, self._check_writer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._sample_topics = (*(strain_topic(t) for t in TAILS), BASE_ACCEL_TOPIC)
        self._taken_ns: dict[str, int] = {}  # sample topic -> newest stamp taken
        self._acked_ns = -1
        self._since_ack = 0
        if s.acknowledge_samples:
            self._ack_pub = self.create_publisher(Header, SAMPLE_ACK_TOPIC, LOCKSTEP_QOS)
            self._ack_encoder = HeaderEncoder(self.get_fully_qualified_name())
            self.create_timer(0.02, self._acknowledge, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording into {self.path} "
                               f"({'all topics' if s.all_topics else f'{len(s.topics)} topics'}, "
                               f"{s.segment_duration_s:g} s segments, {s.timestamps} timestamps)")

    # -- metadata -------------------------------------------------------------------------------
    def add_node_parameters(self, fqn: str, parameters: Mapping[str, Any], source: str = "direct") -> None:
        """Store a node's parameter set in the metadata (``source``: how it was read; "direct" wins)."""
        fetch = self._fetches.pop(fqn, None) if source == "direct" else None
        if fetch is not None:
            fetch.destroy()
        if source != "direct" and self._nodes.get(fqn, {}).get("source") == "direct":
            return
        self._nodes[fqn] = {"parameters": dict(parameters), "source": source, "captured_wall_ns": time.time_ns()}
        self._update_metadata()

    def set_experiment(self, experiment: Mapping[str, Any] | None) -> None:
        """Store the experiment document (the runner knows it; across processes: ``experiment_file``)."""
        self._experiment = experiment
        self._update_metadata()

    def _on_program(self, msg: String) -> None:
        try:
            self._program = decode_document(msg.data, PROGRAM_SCHEMA, "excitation program")["program"]
        except (ConfigError, KeyError) as err:
            self.get_logger().error(f"excitation program not stored in the metadata: {err}")
            return
        self._update_metadata()

    def _on_rig_description(self, description, error) -> None:
        if description is None:
            self.get_logger().error(f"rig description not stored in the metadata: {error}")
            return
        self._rig_description = to_mapping(description)
        self._update_metadata()

    def _update_metadata(self) -> None:
        doc = experiment_metadata(wall_clock_start_ns=self.writer.wall_clock_start_ns, nodes=self._nodes,
                                  excitation_program=self._program, rig_description=self._rig_description,
                                  experiment=self._experiment, packages=self._packages, revision=self._revision)
        self.writer.set_custom_data(EXPERIMENT_KEY, encode_metadata(doc))

    def _wants_node(self, fqn: str) -> bool:
        return "*" in self.settings.metadata_nodes or fqn in self.settings.metadata_nodes

    # -- discovery ------------------------------------------------------------------------------
    def _discover(self) -> None:
        """Discovery timer: new topics, then the parameters of new nodes."""
        self._discover_topics()
        self._discover_nodes()

    def _discover_topics(self) -> None:
        names_types = dict(self.get_topic_names_and_types())
        wanted = names_types if self.settings.all_topics else self.settings.topics
        for topic in wanted:
            if topic == BAG_METADATA_TOPIC:  # (a player's replay of a bag: the writer writes its own)
                continue
            if topic not in self._subs and topic not in self._refused and topic in names_types:
                infos = self.get_publishers_info_by_topic(topic)
                self._subscribe(topic, names_types[topic][0], [i.qos_profile for i in infos])
        for topic in self._subs:
            if topic not in self._ids:
                self._register(topic)

    def _discover_nodes(self) -> None:
        # Not at construction: an in-process caller hands the parameters over directly first.
        for name, namespace in self.get_node_names_and_namespaces():
            fqn = namespace.rstrip("/") + "/" + name
            if fqn not in self._nodes and fqn not in self._fetches and self._wants_node(fqn):
                self._fetches[fqn] = _ParameterFetch(self, fqn, self._on_parameters)
        for fetch in list(self._fetches.values()):
            fetch.poll()

    def _on_parameters(self, fqn: str, parameters: dict, source: str) -> None:
        self._fetches.pop(fqn, None)
        self.add_node_parameters(fqn, parameters, source)

    def _subscribe(self, topic: str, msgtype: str, offers: list) -> None:
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError):
            self.get_logger().error(f"not recording {topic}: no Python message class for {msgtype}")
            self._refused.add(topic)
            return
        self._types[topic] = msgtype
        self._subs[topic] = self.create_subscription(
            cls, topic, functools.partial(self._on_message, topic),
            subscription_qos(offers, self.settings.subscription_depth), raw=True)

    def _register(self, topic: str) -> int | None:
        """Enter a topic in the bag once its publishers are known; None if it cannot be recorded."""
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return None
        try:
            tid = self.writer.add_topic(topic, self._types[topic], [offered_profile(i.qos_profile) for i in infos],
                                        str(infos[0].topic_type_hash))
        except BagError as err:
            self.get_logger().error(str(err))
            self._refused.add(topic)
            self.destroy_subscription(self._subs.pop(topic))
            return None
        self._ids[topic] = tid
        return tid

    # -- the hot path ---------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes) -> None:
        self._counts[topic] += 1
        tid = self._ids.get(topic)
        if tid is None:
            tid = self._register(topic)
            if tid is None:
                return
        if self._receive_clock is None:
            self.writer.put(tid, data)
        else:
            self.writer.put(tid, data, self._receive_clock.now().nanoseconds)
        if self.settings.acknowledge_samples and topic in self._sample_topics:
            self._taken_ns[topic] = max(self._taken_ns.get(topic, -1), decode_stamp(data))
            if topic == BASE_ACCEL_TOPIC:
                self._since_ack += 1
                if self._since_ack >= self.settings.ack_every_samples:
                    self._acknowledge()

    def taken_through_ns(self) -> int:
        """The newest sample instant taken on every sample topic (-1 until each has one; acknowledge_samples)."""
        if len(self._taken_ns) < len(self._sample_topics):
            return -1
        return min(self._taken_ns.values())

    def _acknowledge(self) -> None:
        """Publish the newest sample taken on every sample topic, if it advanced and the writer keeps up."""
        if len(self._taken_ns) < len(self._sample_topics) or self._closing:
            return
        newest = min(self._taken_ns.values())
        if newest > self._acked_ns and self.writer.queue_depth < ACK_QUEUE_LIMIT:
            self._ack_pub.publish(self._ack_encoder.encode(newest))
            self._acked_ns = newest
            self._since_ack = 0

    def drain(self, stop_wall_ns: int, quiet_s: float, timeout_s: float, interrupted=lambda: False) -> None:
        """Take, directly from the subscriptions, everything published before wall time ``stop_wall_ns``.

        A topic is complete once a message published after the stop has been
        taken from it (each publisher delivers in order), or once it has been
        quiet for ``quiet_s``; gives up after ``timeout_s`` or when
        ``interrupted()``. Publication times are the middleware's source
        timestamps.
        """
        start = time.monotonic()
        deadline = start + timeout_s
        last_activity = dict.fromkeys(self._subs, start)
        complete: set[str] = set()
        quiet: list[str] = []
        count = 0
        while len(complete) < len(self._subs) and time.monotonic() < deadline and not interrupted():
            taken = False
            for topic, sub in self._subs.items():
                while topic not in complete:
                    with sub.handle:
                        message = sub.handle.take_message(sub.msg_type, True)
                    if message is None:
                        break
                    taken = True
                    count += 1
                    last_activity[topic] = time.monotonic()
                    self._on_message(topic, message[0])
                    if message[1]["source_timestamp"] > stop_wall_ns:
                        complete.add(topic)
                if topic not in complete and time.monotonic() - last_activity[topic] > quiet_s:
                    complete.add(topic)
                    quiet.append(topic)
            if not taken:
                time.sleep(0.005)
        missing = sorted(set(self._subs) - complete)
        self.get_logger().info(
            f"stopping: took {count} more messages in {time.monotonic() - start:.2f} s; "
            f"quiet: {', '.join(quiet) or '-'}"
            + (f"; gave up waiting for {', '.join(missing)}" if missing else ""))

    # -- stopping -------------------------------------------------------------------------------
    def _check_writer(self) -> None:
        if self.write_error is not None or self.writer.error is None:
            return
        self.write_error = f"cannot write bag {self.path}: {self.writer.error}"
        self.get_logger().error(f"{self.write_error}; recording stopped (every message from now on is lost)")
        status = DiagnosticStatus(level=DiagnosticStatus.ERROR, name="bag_recorder: writer",
                                  message=self.write_error[:200], hardware_id="bag_recorder",
                                  values=[KeyValue(key=k, value=str(v))
                                          for k, v in dataclasses.asdict(self.writer.stats()).items()])
        self._diag_pub.publish(DiagnosticArray(status=[status]))

    def _on_stop(self, request, response):
        self.stop_requested = True
        self.stop_wall_ns = time.time_ns()
        response.success = True
        response.message = f"stopping: closing {self.path}"
        return response

    def _on_status(self, request, response):
        stats = self.writer.stats()
        response.success = True
        response.message = json.dumps({**dataclasses.asdict(stats), "queue_depth": self.writer.queue_depth,
                                       "latest_stamp_ns": self.writer.latest_stamp_ns,
                                       "closing_segment": self.writer.closing,
                                       "open_segment_messages": self.writer.open_segment_messages,
                                       "topics": dict(self._counts),
                                       "nodes": sorted(self._nodes),
                                       "bag": str(self.path)})
        return response

    @property
    def received(self) -> int:
        """Messages taken so far (queued or written)."""
        return self.writer.received

    def close(self) -> WriterStats:
        """Stop subscribing, write everything queued and close the bag (idempotent)."""
        if not self._closing:
            self._closing = True
            for topic in list(self._subs):
                self.destroy_subscription(self._subs.pop(topic))
            for fetch in self._fetches.values():
                fetch.destroy()
            self._fetches = {}
            self._update_metadata()
            self._closed_stats = self.writer.close()
            st = self._closed_stats
            self.get_logger().info(f"closed {self.path}: {st.written} messages in {st.segments} segments, "
                                   f"{st.dropped} dropped, queue peak {st.max_queue_depth}")
        return self._closed_stats

    def destroy_node(self) -> None:
        try:
            if not self._closing:
                try:
                    self.close()
                except BagError:
                    if self.writer.error is None:  # (a write failure: reported by _check_writer or the run)
                        raise
                    self._check_writer()
        finally:
            super().destroy_node()


def _load_experiment_file(path: str) -> dict:
    return load_yaml_file(path, "experiment_file")


def spin_until_quiet(executor, node: BagRecorderNode, quiet_s: float, timeout_s: float) -> None:
    """Spin until ``node`` has received nothing for ``quiet_s`` (at most ``timeout_s``): the graph has stopped."""
    deadline = time.monotonic() + timeout_s
    last_count, last_change = node.received, time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=min(0.05, quiet_s))
        now = time.monotonic()
        if node.received != last_count:
            last_count, last_change = node.received, now
        elif now - last_change >= quiet_s:
            return


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_identification bag_recorder``.

    Like :func:`tail_common.ros.node_main.run_node`, but with its own SIGINT/SIGTERM
    handling so that a clean stop first takes what was already delivered.
    """
    exit_with_parent("bag_recorder")
    apply_rig_transport()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signals = threading.Event()
    count = [0]

    stop_wall_ns = []

    def on_signal(signum, frame) -> None:
        count[0] += 1
        stop_wall_ns.append(time.time_ns())
        signals.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = executor = None
    code = 0
    try:
        node = BagRecorderNode()
        executor = make_executor()
        executor.add_node(node)
        freeze_startup_objects()
        while not signals.is_set() and not node.stop_requested and rclpy.ok() and node.write_error is None:
            executor.spin_once(timeout_sec=0.1)
        if node.write_error is not None:
            raise BagError(node.write_error)
        first = count[0]  # a further signal skips the wait
        s = node.settings
        node.drain(node.stop_wall_ns or (stop_wall_ns[0] if stop_wall_ns else time.time_ns()), s.drain_quiet_s,
                   s.drain_timeout_s, interrupted=lambda: count[0] > first)
        node.close()
    except BagError as err:
        print(f"[bag_recorder] error: {err}", file=sys.stderr)
        code = 2 if node is None else 1
    except ConfigError as err:
        print(f"[bag_recorder] error: {err}", file=sys.stderr)
        code = 2
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    raise SystemExit(code)


if __name__ == "__main__":
    main()
