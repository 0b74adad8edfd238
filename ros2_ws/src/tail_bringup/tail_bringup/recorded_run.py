"""Run the rig's node graph while a recorder writes everything into a bag: what the runner and main job share.

:func:`record_run` brings the graph up (all in one process, or each node in
its own process, like :class:`~tail_bringup.graph.InProcessGraph` /
:class:`~tail_bringup.graph.ProcessGraph`) with a
:class:`~tail_bags.recorder.BagRecorderNode` recording the rig
topics into ``bag_path``, runs it for ``duration_s`` of rig time (or until
``stop(collector)``), stops the recording cleanly and returns; the caller
then builds its report from the bag with :func:`~tail_bags.reader.read_bag`.

* In-process the recorder shares the executor: it gets every node's
  parameters directly before the first sample, so the bag's metadata is
  complete and deterministic.
* With ``processes`` the recorder is the installed ``bag_recorder``
  executable, started -- and waited for, until its subscriptions are on the
  graph -- before any rig node exists, and stopped with SIGINT (its clean
  stop); it reads the nodes' parameters through their parameter services.
  The plant does not exit when its run ends: the run's end is its
  ``/diagnostics`` state (``done`` or ``faulted``, with the number of
  samples it published), then the recorder is asked (``~/status``) until it
  holds every graph node's parameters and has received every sample and
  command, and only then is the graph stopped. Otherwise, on a loaded
  machine, a short run could end before the recorder reached a node's
  parameter services (the bag would lack its parameters), and a recorder
  lagging behind would lose the samples still unacknowledged when their
  publisher's process exits. A recorder that is not there within
  ``CATCH_UP_WAIT_S`` is an error naming what it lacks.
  The order matters: discovery is two one-way handshakes, and a plant that
  already sees a late recorder's subscription may publish before the
  recorder has matched the plant's publisher, and those first samples would
  be lost to it.
* The plant waits at start until every strain topic has all its
  subscribers (controller, recorder, collector) -- ``min_strain_subscribers``
  -- so the bag starts at sample 0; and every controller subscribes to its
  strain only once the plant, the recorder (and the collector) are matched
  to its command topic (``min_command_subscribers``), so the bag holds its
  first command too (a recorder matched late to a controller's command
  publisher lost the first 726 of 1000 commands on a loaded machine).
* With ``security`` (processes only: :mod:`tail_bringup.graph`) every process
  runs in its enclave -- the recorder in ``/tail_rig/recorder``, this
  process's monitor in ``/tail_rig/monitor`` -- after one check of the
  keystore, the enclaves and the middleware's plugins.
* The recorder paces the plant (its ``acknowledge_samples``, the plant's
  ``pacing_subscribers``): the plant never runs more than its pacing window
  ahead of what the recorder has taken, so a run with no controller in the
  loop (nothing else holds the plant back) records every sample however fast
  it runs, and a recorder starved of CPU slows the run instead of losing data.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import pathlib
import signal
import subprocess
import time
from typing import Any, Callable, Mapping

from tail_bags.recorder import BagRecorderNode, RecorderSettings, node_parameters, spin_until_quiet
from tail_bags.writer import WriterStats
from tail_common.access_policy import ENCLAVE_ROOT, enclave_of_node
from tail_common.config import from_mapping, to_mapping
from tail_common.errors import BagError, InvalidRunError
from tail_common.parameters import TAILS
from tail_common.process_lifetime import child_environment
from tail_common.ros.collector import SampleCollector
from tail_common.ros.stamps import ns_from_stamp
from tail_common.topics import BASE_ACCEL_TOPIC, PROGRESS_TOPIC, command_topic, strain_topic

from .graph import (END_CHECK_PERIOD_S, OPERATOR_ENCLAVE, InProcessGraph, ProcessGraph, executable_path, node_specs,
                    ros_args)
from .graph_spec import ControllerSpec, GraphSpec

__all__ = ["Recording", "RecordedRun", "record_run", "start_recorder_process", "wait_for_recorder"]

#: The enclave of this process's monitor (and collector) in a secured run.
MONITOR_ENCLAVE = f"{ENCLAVE_ROOT}/monitor"


def monitor_enclave(graph: GraphSpec) -> str:
    """The enclave of a secured run's monitor: read-only, or the operator's when the run drives a rig bridge.

    Through a bridge the monitor disarms the outputs when the run stops early (``/rig/arm`` false,
    :func:`_disarmed_at_exit`), which only the operator's enclave may call (the access policy); on the
    simulator it only watches.
    """
    return MONITOR_ENCLAVE if graph.rig == "sim" else OPERATOR_ENCLAVE


#: A recorder that has not seen a message for this long (wall s) after the plant finished has everything.
QUIET_S = 0.3
#: Wall time (s) the recorder may take, after the run, to hold every node's parameters and every sample.
CATCH_UP_WAIT_S = 30.0


@dataclasses.dataclass(frozen=True)
class Recording:
    """How a run is recorded: the bag, how long, where the nodes run, what goes into the metadata.

    Attributes
    ----------
    bag_path : bag to create (must not exist)
    duration_s : rig time to run (the plant's ``duration_s``)
    processes : each node in its own process (the installed executables), else all in one executor
    collect : also run a live SampleCollector, handed to ``record_run``'s ``stop``
    recorder : recorder settings other than the bag path (``segment_duration_s``, ``compression``, ...), checked
    experiment : a document stored in the metadata (in-process); across processes use ``experiment_file``
    experiment_file : a YAML file the recorder stores in the metadata
    log_dir : folder for the processes' logs (None: no logs)
    timeout_s : wall-clock limit of the run (None = none)
    security : a :class:`tail_security.bringup.Security`: every node in its enclave (needs ``processes``)
    """

    bag_path: pathlib.Path
    duration_s: float
    processes: bool = False
    collect: bool = False
    recorder: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    experiment: Mapping[str, Any] | None = None
    experiment_file: str | None = None
    log_dir: pathlib.Path | None = None
    timeout_s: float | None = None
    security: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "bag_path", pathlib.Path(self.bag_path))
        if self.log_dir is not None:
            object.__setattr__(self, "log_dir", pathlib.Path(self.log_dir))
        if not self.duration_s > 0:
            raise BagError(f"recording duration_s = {self.duration_s!r} must be > 0 s")
        if self.security is not None and not self.processes:
            raise BagError("a secured recording runs every node in its own process (an in-process graph is one DDS "
                           "participant, one identity): set processes")
        self.recorder_settings()  # checked now

    def recorder_settings(self) -> RecorderSettings:
        """The recorder's settings for this recording (bag path and experiment file filled in)."""
        params = {"acknowledge_samples": True, **self.recorder, "output": str(self.bag_path)}
        if self.experiment_file:
            params["experiment_file"] = str(self.experiment_file)
        return from_mapping(RecorderSettings, params, where="recorder", require_all=False)

    def recorder_parameters(self) -> dict[str, Any]:
        """The recorder node's ROS parameters (what differs from its defaults)."""
        defaults = to_mapping(RecorderSettings())
        return {k: v for k, v in to_mapping(self.recorder_settings()).items() if v != defaults[k]}


@dataclasses.dataclass(frozen=True)
class RecordedRun:
    """Outcome of :func:`record_run`; the data are in the bag."""

    bag_path: pathlib.Path
    rig_time_s: float
    wall_s: float
    fault: str | None
    stats: WriterStats | None
    stopped_early: bool
    #: Why the lockstep run is invalid (a wall-clock fallback fired), None when it is valid; see record_run.
    invalid: str | None = None
    #: The rig bridge's last ``/diagnostics`` values (counters, the real-time account), None without a bridge.
    bridge: dict | None = None


def _subscribers_per_strain_topic(spec: GraphSpec, collect: bool) -> int:
    """Subscribers every strain topic must have before the plant starts: recorder, collector, controller."""
    return 1 + int(collect) + int(len(spec.present_tails) == len(TAILS))


def _with_command_subscribers(spec: GraphSpec, collect: bool) -> GraphSpec:
    """Every controller waits for the plant, the recorder (and the collector) on its command topic first."""
    needed = 2 + int(collect)
    controllers = {t: None if c is None else ControllerSpec({**c.parameters, "min_command_subscribers": needed})
                   for t, c in spec.controllers.items()}
    return dataclasses.replace(spec, controllers=controllers)


def record_run(graph: GraphSpec, recording: Recording, *, domain_id: int | None = None,
               stop: Callable[[SampleCollector | None], bool] | None = None,
               progress: Callable[[float], None] | None = None, progress_period_s: float = 0.5,
               extra_nodes: tuple = (), extra_strain_subscribers: int = 0) -> RecordedRun:
    """Run ``graph`` for ``recording.duration_s`` of rig time, recording it into its bag (module docstring).

    Parameters
    ----------
    graph : the rig's nodes
    recording : the bag, the duration, where the nodes run, the metadata
    domain_id : DDS domain (None = the environment's ROS_DOMAIN_ID)
    stop : ``stop(collector)`` -> True ends the run early (checked while spinning)
    progress : called with the rig time (s) every ``progress_period_s`` of wall time
    extra_nodes : factories ``f(context) -> Node`` of more nodes in the graph's executor (in-process only),
        e.g. a continuation driver in place of the generator
    extra_strain_subscribers : subscribers of every strain topic among ``extra_nodes`` (the plant waits for them)

    Raises :class:`BagError` at once when the recorder cannot write (the disk is full: within one segment) or
    a graph process exits during the run, and :class:`InvalidRunError` after a complete run whose lockstep
    was broken by a wall-clock fallback (the plant's ``invalid_reason``; the bag is closed and kept).
    """
    if recording.bag_path.exists():
        raise BagError(f"bag {recording.bag_path} exists already; choose a new path (nothing was overwritten)")
    graph = _with_command_subscribers(graph, recording.collect)
    graph = graph.with_plant(duration_s=float(recording.duration_s),
                             min_strain_subscribers=_subscribers_per_strain_topic(graph, recording.collect)
                             + int(extra_strain_subscribers),
                             pacing_subscribers=int(recording.recorder_settings().acknowledge_samples))
    tick = _Ticker(progress, progress_period_s)
    if recording.processes:
        if extra_nodes:
            raise BagError("extra nodes run in the graph's executor: record this run in-process (processes=False)")
        run = _run_processes(graph, recording, domain_id=domain_id, stop=stop, tick=tick)
    else:
        run = _run_in_process(graph, recording, domain_id=domain_id, stop=stop, tick=tick, extra_nodes=extra_nodes)
    if run.invalid:
        raise InvalidRunError(f"the lockstep run recorded in {run.bag_path} is invalid: {run.invalid}; its samples "
                              "are not the deterministic ones (the bag is kept); rerun it")
    return run


class _Ticker:
    """Calls ``progress(rig_time_s)`` at most every ``period_s`` of wall time."""

    def __init__(self, progress, period_s: float):
        self.progress = progress
        self.period_s = period_s
        self.next = 0.0

    def __call__(self, rig_time_s: float, force: bool = False) -> None:
        now = time.monotonic()
        if self.progress is not None and (force or now >= self.next):
            self.next = now + self.period_s
            self.progress(rig_time_s)


def _run_in_process(graph: GraphSpec, recording: Recording, *, domain_id, stop, tick, extra_nodes=()) -> RecordedRun:
    from rclpy.parameter import Parameter

    collect, timeout_s = recording.collect, recording.timeout_s
    overrides = [Parameter(k, value=v) for k, v in recording.recorder_parameters().items()]
    extra = [lambda c: BagRecorderNode(context=c, parameter_overrides=overrides)]
    if collect:
        extra.append(lambda c: SampleCollector(context=c))
    extra.extend(extra_nodes)
    wall0 = time.monotonic()
    deadline = None if timeout_s is None else wall0 + timeout_s
    with InProcessGraph(graph, extra=tuple(extra), domain_id=domain_id) as graph:
        rec = graph.extra[0]
        collector = graph.extra[1] if collect else None
        for node in graph.nodes:
            if node is not rec:
                rec.add_node_parameters(node.get_fully_qualified_name(), node_parameters(node), "direct")
        if recording.experiment is not None:
            rec.set_experiment(recording.experiment)
        stopped = False

        def interrupted() -> bool:
            nonlocal stopped
            tick(graph.plant.rig.t_s)
            stopped = stop is not None and stop(collector)
            return (stopped or rec.writer.error is not None
                    or (deadline is not None and time.monotonic() > deadline))

        # A run that only waits for its end is checked on a timer among the events (faster); one with a stop
        # condition after every event (it stops where the condition holds).
        if graph.spin_until(interrupted, check_period_s=END_CHECK_PERIOD_S if stop is None else None) and not stopped:
            if rec.writer.error is not None:
                raise BagError(f"the recorder cannot write {recording.bag_path} (rig time "
                               f"{graph.plant.rig.t_s:.3f} s): {rec.writer.error}; the run was stopped (free space, "
                               "then rerun)")
            if not graph.plant.done:
                raise TimeoutError(f"the run did not finish within {timeout_s:g} s of wall time")
        tick(graph.plant.rig.t_s, force=True)
        # Every sample the plant published is taken before the recorder stops: a quiet second alone is a
        # timing assumption (on a loaded machine the last second of a stopped run arrived after such a pause).
        last_ns = graph.plant.published_sample_ns
        wait_until = time.monotonic() + CATCH_UP_WAIT_S
        while last_ns is not None and rec.taken_through_ns() < last_ns and time.monotonic() < wait_until:
            graph.spin_once()
        spin_until_quiet(graph.executor, rec, QUIET_S, 10.0)
        stats = rec.close()
        fault = str(graph.plant.fault) if graph.plant.fault else None
        rig_time_s = graph.plant.rig.t_s
        invalid = graph.plant.invalid_reason
    return RecordedRun(recording.bag_path, rig_time_s, time.monotonic() - wall0, fault, stats, stopped, invalid)


def _run_processes(graph: GraphSpec, recording: Recording, *, domain_id, stop, tick) -> RecordedRun:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg

    from tail_common.ros.node_main import make_executor
    from tail_plant_sim.settings import STATUS_NAME as PLANT_STATUS_NAME
    from tail_rig_bridge.bridge_node import STATUS_NAME as BRIDGE_STATUS_NAME

    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    security = recording.security
    if security is not None:
        security.check([monitor_enclave(graph), enclave_of_node("/bag_recorder")])  # (ProcessGraph: its nodes')
        env = security.environment(env)
    collect, timeout_s, log_dir = recording.collect, recording.timeout_s, recording.log_dir
    bag_path = recording.bag_path
    if log_dir:
        log_dir.mkdir(parents=True, exist_ok=True)
    graph = graph.with_plant(shutdown_when_done=False).with_session()  # (one session, one target port)
    # (the nodes whose parameters the bag must hold: not the emulated target, no node, nor the arming step,
    # which exits once it armed the bridge)
    graph_nodes = {spec.node_name for spec in node_specs(graph) if not spec.plain and spec.name != "rig_arming"}
    wall0 = time.monotonic()
    deadline = None if timeout_s is None else wall0 + timeout_s
    context = rclpy.Context()
    with _environment(env if security is not None else None):  # (rcl reads ROS_SECURITY_* of this process)
        rclpy.init(context=context, domain_id=domain_id,
                   args=None if security is None else ["--ros-args", *security.ros_arguments(monitor_enclave(graph))])
    monitor = SampleCollector(context=context) if collect else Node("experiment_monitor", context=context)
    rig_time = [0.0]
    monitor.create_subscription(ClockMsg, "/clock", lambda m: rig_time.__setitem__(0, ns_from_stamp(m.clock) * 1e-9),
                                10)
    plant_end: dict[str, str] = {}  # the plant's diagnostics values once its state is done or faulted
    bridge_status: dict[str, str] = {}  # the bridge's newest diagnostics values (rig emulator / udp)

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            values = {v.key: v.value for v in status.values}
            if status.name == PLANT_STATUS_NAME and values.get("state") in ("done", "faulted") and not plant_end:
                plant_end.update(values, message=status.message)
            elif status.name == BRIDGE_STATUS_NAME:  # (rig emulator / udp: the bridge's account, its end)
                bridge_status.clear()
                bridge_status.update(values, message=status.message, _received=str(time.monotonic()))
                if values.get("state") == "done" and values.get("armed") == "false" and not plant_end:
                    # The published samples are the bridge's count (lost ones never are).
                    plant_end.update(values, message=status.message, sample=values.get("samples", "0"))

    monitor.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    executor = make_executor(context)
    executor.add_node(monitor)
    log = open(log_dir / "bag_recorder.log", "wb") if log_dir else subprocess.DEVNULL
    recorder = start_recorder_process(recording.recorder_parameters(), env, log,
                                      enclave=None if security is None else enclave_of_node("/bag_recorder"))
    stopped = False
    fault = None
    try:
        wait_for_recorder(monitor, executor, recorder, 30.0)
        with ProcessGraph(graph, env=env, log_dir=str(log_dir) if log_dir else None, security=security) as processes, \
                _disarmed_at_exit(processes.processes.get("rig_bridge"), monitor, executor, bridge_status,
                                  arming=processes.processes.get("rig_arming")) as disarm:
            end_of_run = processes.end_of_run
            plant_proc = processes.processes[end_of_run]
            while not plant_end and plant_proc.poll() is None:
                executor.spin_once(timeout_sec=0.05)
                _check_processes(processes.processes, recorder, log_dir, end_of_run)
                tick(rig_time[0])
                if stop is not None and stop(monitor if collect else None):
                    stopped = True
                    disarm()  # (the run ends here: outputs to 0 V now, not when the graph goes away)
                    break
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"the run did not finish within {timeout_s:g} s of wall time")
            if plant_proc.poll() is not None:
                raise BagError(f"{end_of_run} exited with code {plant_proc.returncode} during the run"
                               + (f"; see {log_dir / (end_of_run + '.log')}" if log_dir else ""))
            if plant_end.get("state") == "faulted":
                fault = f"the plant faulted: {plant_end['message']}"
            tick(rig_time[0], force=True)
            samples = int(plant_end.get("sample", 0))
            topics = [strain_topic(t) for t in TAILS] + [BASE_ACCEL_TOPIC] + [
                command_topic(t) for t in graph.present_tails]
            missing = _wait_for_recorder_to_catch_up(monitor, executor, recorder, graph_nodes,
                                                     {topic: samples for topic in topics}, CATCH_UP_WAIT_S,
                                                     strict=graph.rig == "sim")
            if missing:  # (a real-time rig: the recorder cannot pace it, what it missed is said, not hidden)
                bridge_status["recorder_missing"] = ", ".join(sorted(missing))
            # Let the recorder take the last messages before the graph goes away.
            time.sleep(QUIET_S)
        recorder.send_signal(signal.SIGINT)
        code = recorder.wait(timeout=30.0)
        if code != 0:
            raise BagError(f"bag_recorder exited with code {code} while closing {bag_path}"
                           + (f"; see {log_dir / 'bag_recorder.log'}" if log_dir else ""))
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
        if log is not subprocess.DEVNULL:
            log.close()
        executor.shutdown()
        monitor.destroy_node()
        rclpy.shutdown(context=context)
    return RecordedRun(bag_path, rig_time[0], time.monotonic() - wall0, fault, None, stopped,
                       plant_end.get("invalid_reason") or None, dict(bridge_status) or None)


#: Wall time (s) a run stopped early gives the bridge to ramp to 0 V and report itself disarmed.
DISARM_WAIT_S = 10.0


#: Wall time (s) the arming step gets to exit on SIGINT before it is killed (a disarm waits for its end).
ARMING_STOP_S = 5.0


@contextlib.contextmanager
def _disarmed_at_exit(bridge: subprocess.Popen | None, node, executor, bridge_status: Mapping[str, str],
                      arming: subprocess.Popen | None = None):
    """Yields ``disarm()``; on leaving the block (an early stop, an error, Ctrl-C) the bridge is disarmed first.

    ``bridge`` is the rig bridge's process (None: no bridge, nothing to do); ``arming`` the arming step's
    (``tail_arm_rig``), which ``disarm()`` ends first when it is still running -- a run stopped before
    the bridge accepted its request would otherwise be armed after the disarm (SIGINT, then SIGKILL after
    :data:`ARMING_STOP_S`; a request it sent just before has reached the bridge or is lost with it).

    A run through the rig bridge that ends before the bridge's own end (``stop``, an exception, a
    KeyboardInterrupt) would otherwise leave the outputs armed until its process is stopped (then only
    the target's watchdog drives 0 V). ``disarm()`` asks ``/rig/arm`` false -- the bridge ramps both
    tails to 0 V at the slew limit, then disarms -- and waits (at most :data:`DISARM_WAIT_S`) until its
    ``/diagnostics`` say ``armed: false``; once per run, and not at all after the bridge's own end or exit.
    """
    done = [bridge is None]

    def disarm() -> None:
        if done[0]:
            return
        _stop_arming(arming)
        ended = bridge_status.get("state") == "done" and bridge_status.get("armed") == "false"
        if bridge.poll() is not None or ended:
            return
        done[0] = True
        if not _disarm_bridge(node, executor, bridge_status, DISARM_WAIT_S):
            node.get_logger().warning(f"the rig bridge did not report itself disarmed within {DISARM_WAIT_S:g} s; "
                                      "the graph is stopped anyway (the target's own watchdog drives 0 V)")

    try:
        yield disarm
    finally:
        disarm()


def _stop_arming(arming: subprocess.Popen | None) -> None:
    """End the arming step if it still runs (it must not arm after a disarm): SIGINT, then SIGKILL."""
    if arming is None or arming.poll() is not None:
        return
    arming.send_signal(signal.SIGINT)
    try:
        arming.wait(timeout=ARMING_STOP_S)
    except subprocess.TimeoutExpired:
        arming.kill()
        arming.wait()


def _disarm_bridge(node, executor, bridge_status: Mapping[str, str], timeout_s: float) -> bool:
    """Ask the bridge to ramp to 0 V and disarm (``/rig/arm`` false); True once it reports itself disarmed."""
    from std_srvs.srv import SetBool

    from tail_common.topics import ARM_SERVICE

    client = node.create_client(SetBool, ARM_SERVICE)
    deadline = time.monotonic() + timeout_s
    try:
        while not client.service_is_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if not client.service_is_ready():
            return False
        asked = time.monotonic()
        future = client.call_async(SetBool.Request(data=False))
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        # (the bridge publishes /diagnostics once the ramp completed: a warning event)
        while time.monotonic() < deadline and not (bridge_status.get("armed") == "false"
                                                   and float(bridge_status.get("_received", 0.0)) > asked):
            executor.spin_once(timeout_sec=0.05)
        return bridge_status.get("armed") == "false"
    finally:
        node.destroy_client(client)


def _last_line(log_dir, name: str) -> str:
    """The last line of a process's log (its one-line error), or an empty string."""
    if not log_dir:
        return ""
    try:
        lines = [line for line in (log_dir / f"{name}.log").read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return ""
    return f": {lines[-1][:300]}" if lines else ""


def _check_processes(processes: Mapping[str, subprocess.Popen], recorder: subprocess.Popen, log_dir,
                     end_of_run: str = "plant_simulator") -> None:
    """Stop the run at once when a graph process or the recorder has exited before the plant's end.

    The arming step (``rig_arming``) exits by design once it armed the bridge: only a failure counts.
    """
    for name, proc in [*processes.items(), ("bag_recorder", recorder)]:
        if name == "rig_arming" and proc.poll() == 0:
            continue
        if name != end_of_run and proc.poll() is not None:
            raise BagError(f"{name} exited with code {proc.returncode} during the run{_last_line(log_dir, name)}"
                           + (f" (log {log_dir / (name + '.log')})" if log_dir else ""))


def _wait_for_recorder_to_catch_up(node, executor, process: subprocess.Popen, fqns: set[str],
                                   counts: Mapping[str, int], timeout_s: float, strict: bool = True) -> set[str]:
    """Ask the recorder process (``/bag_recorder/status``) until it has every node's parameters and message.

    Every node in ``fqns``, and at least ``counts[topic]`` messages on each topic. Returns what is
    missing after ``timeout_s`` when not ``strict`` (a real-time rig through the bridge, which no
    recorder paces: a recorder starved of CPU loses messages, and the run says how many); raises
    :class:`BagError` then when ``strict`` (the lockstep plant, which the recorder paces).
    """
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, "/bag_recorder/status")
    deadline = time.monotonic() + timeout_s
    missing = set(fqns) | set(counts)
    try:
        while time.monotonic() < deadline:
            if process.poll() is not None:
                raise BagError(f"bag_recorder exited with code {process.returncode} before it had every "
                               "node's parameters")
            if client.service_is_ready():
                future = client.call_async(Trigger.Request())
                while not future.done() and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.05)
                if future.done():
                    status = json.loads(future.result().message)
                    received = status.get("topics", {})
                    missing = (fqns - set(status.get("nodes", ()))) | {
                        f"{topic} ({received.get(topic, 0)} of {n} messages)" for topic, n in counts.items()
                        if received.get(topic, 0) < n}
                    if not missing:
                        return set()
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
    finally:
        node.destroy_client(client)
    if not strict:
        return missing
    raise BagError(f"bag_recorder did not get {', '.join(sorted(missing))} within {timeout_s:g} s of the run's end "
                   "(node parameters or messages): the bag would be incomplete")


def start_recorder_process(params: Mapping[str, Any], env: Mapping[str, str], output=subprocess.DEVNULL,
                           name: str | None = None, enclave: str | None = None) -> subprocess.Popen:
    """Start the installed ``bag_recorder`` with these parameters (node name, enclave), in its own session."""
    args = ros_args(params, enclave=enclave)
    if name:
        args[1:1] = ["-r", f"__node:={name}"]
    return subprocess.Popen([executable_path("tail_bags", "bag_recorder"), *args], env=child_environment(env),
                            stdout=output, stderr=subprocess.STDOUT, start_new_session=True)


def wait_for_recorder(node, executor, process: subprocess.Popen, timeout_s: float) -> None:
    """Spin ``node``'s executor until a recorder's subscriptions are on the graph; BagError if it exits first.

    The recorder subscribes the rig topics in order, ``/excitation/progress`` and ``/diagnostics`` among
    the last, which nothing else on the rig subscribes.
    """
    deadline = time.monotonic() + timeout_s
    while node.count_subscribers(PROGRESS_TOPIC) < 1 or node.count_subscribers("/diagnostics") < 1:
        if process.poll() is not None:
            raise BagError(f"bag_recorder exited with code {process.returncode} at start (bad parameters or bag path?)")
        if time.monotonic() > deadline:
            raise TimeoutError(f"bag_recorder did not subscribe within {timeout_s:g} s")
        executor.spin_once(timeout_sec=0.05)


@contextlib.contextmanager
def _environment(env: Mapping[str, str] | None):
    """Replace this process's environment by ``env`` inside the block (None: leave it)."""
    if env is None:
        yield
        return
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)
