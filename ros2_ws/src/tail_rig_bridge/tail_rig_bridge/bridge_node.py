"""rig_bridge: the plant simulator's stand-in on a real rig (thin: the logic is in :mod:`.bridge_core`).

It publishes what ``plant_simulator`` publishes -- each tail's strain (``JointState``: position = strain
ue, effort = excitation force ue/s^2), ``/base/accel`` (m/s^2), ``/clock`` every ``clock_period_samples``,
the latched ``/rig/description`` (with the calibration) and ``/diagnostics`` -- as the same CDR bytes
(:mod:`tail_common.cdr`), the frames tagged with the session, stamps from the target's sample counter.
Controllers, recorder and identification therefore run unchanged. It forwards each tail's command to
the target and the excitation generator's segments too.

Safety services and topic (``std_srvs``, ``std_msgs``): ``/rig/arm`` (``SetBool``: true arms, false
ramps to 0 V and disarms), ``/rig/estop`` (``Trigger``) and the topic ``/rig/estop`` (``std_msgs/Bool``,
true = e-stop): outputs are 0 V until armed. Every event of the core is logged and on ``/diagnostics``;
each gap in the samples (samples missing between two published ones) is a status of its own there
(:data:`GAP_STATUS_NAME`, :func:`gap_status`: first missing sample and count), so that the bag holds them all.

The datagrams are received on a thread of their own (blocking ``recv``; the core is guarded by a lock
shared with the executor's callbacks), so a sample is published as soon as it came off the wire.

Against lost samples on a loaded machine (a datagram the kernel drops because the socket's receive
buffer is full while the receiver is not running; README, "Rig bridge") the socket asks for
``receive_buffer_bytes`` (:mod:`.udp_socket`: what the OS granted is logged, a warning naming
``net.core.rmem_max`` when less), and the process runs under SCHED_FIFO at ``realtime_priority`` with
locked memory (``lock_memory``; :func:`tail_common.realtime_os.configure_realtime` as the plant simulator
calls it, with its defaults), applied once the receiver thread exists so that it runs at that priority
too. The kernel's count of datagrams dropped on the socket is on ``/diagnostics`` (``kernel_drops``).

The run starts as the plant simulator's does: the first HELLO (the target's sample 0) waits until each
awaited controller publishes its command and each strain topic has ``min_strain_subscribers``
subscribers (the recorder), at most ``startup_timeout_s`` (:meth:`RigBridgeNode._graph_missing`).

Every parameter is a fact of the rig or of the node's start: read-only after start (access policy).
"""

from __future__ import annotations

import socket
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from std_srvs.srv import SetBool, Trigger

from tail_common.cdr import AccelStampedEncoder, CdrError, JointStateEncoder, decode_stamped_joint_state, encode_clock
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS
from tail_common.realtime_os import configure_realtime
from tail_common.ros.description import publish_rig_description
from tail_common.ros.node_main import run_node
from tail_common.ros.parameter_guard import guard_parameters
from tail_common.ros.parameters import config_from_node, declare_config, declare_value, refuse_undeclared_overrides
from tail_common.ros.qos import LATCHED_QOS, LOCKSTEP_QOS
from tail_common.ros.stamps import stamp_from_ns
from tail_common.segments import decode as decode_segment
from tail_common.session import check_session_id, frame_session, tag_frame
from tail_common.topics import (ARM_SERVICE, BASE_ACCEL_TOPIC, CLOCK_TOPIC, DIAGNOSTICS_TOPIC, ESTOP_SERVICE,
                                ESTOP_TOPIC, SEGMENTS_TOPIC, command_topic, strain_topic)
from tail_model.rig import new_session_id

from . import protocol
from .bridge_core import BridgeCore, BridgeSettings
from .calibration import RigCalibration, load_calibration
from .udp_socket import kernel_drops, set_receive_buffer

__all__ = ["RigBridgeNode", "main", "STATUS_NAME", "GAP_STATUS_NAME", "RUN_ACCOUNT_PREFIX", "gap_status"]

STATUS_NAME = "rig_bridge: rig"
#: How the bridge's end-of-run log line starts (:meth:`RigBridgeNode._run_account_line`).
RUN_ACCOUNT_PREFIX = "run account:"
#: The ``/diagnostics`` status of one gap in the samples (one per gap).
GAP_STATUS_NAME = "rig_bridge: gap"


def gap_status(first: int, count: int, period_ns: int) -> DiagnosticStatus:
    """The ``/diagnostics`` status of one gap: samples ``first`` .. ``first + count - 1`` never came (WARN)."""
    values = {"first_missing_sample": first, "missing_samples": count, "first_missing_t_ns": first * period_ns}
    return DiagnosticStatus(level=DiagnosticStatus.WARN, name=GAP_STATUS_NAME, hardware_id="twin_tail_rig",
                            message=f"lost {count} sample(s) from sample {first} (gap {first}-{first + count - 1})",
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


class RigBridgeNode(Node):
    """The bridge on the graph (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("rig_bridge", **kwargs)
        calibration_file = declare_value(self, "calibration_file", "", "calibration file; empty = the shipped one",
                                         read_only=True)
        session_id = declare_value(self, "session_id", "", "names this run of the rig; empty = a random one",
                                   read_only=True)
        self.shutdown_when_done = declare_value(self, "shutdown_when_done", False,
                                                "exit the process once the run has ended (duration_s) and the "
                                                "outputs are at 0 V", read_only=True)
        self._reported_done = False
        self.clock_period_samples = declare_value(self, "clock_period_samples", 100,
                                                  "publish /clock every this many samples", read_only=True)
        declare_config(self, "calibration", load_calibration(calibration_file or None))
        declare_config(self, "", BridgeSettings())
        self.calibration: RigCalibration = config_from_node(self, "calibration", RigCalibration)
        self.settings: BridgeSettings = config_from_node(self, "", BridgeSettings)
        self.session_id = check_session_id(session_id) if session_id else new_session_id()
        c = self.calibration
        self.description = c.description(self.session_id, time.time_ns())
        self._description_pub = publish_rig_description(self, self.description)

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(("0.0.0.0", self.settings.local_port))
        except OSError as err:
            raise ConfigError(f"local_port = {self.settings.local_port}: cannot bind ({err.strerror}); "
                              "choose another or 0") from None
        self.sock.settimeout(0.1)
        self.receive_buffer_granted_bytes, (level, line) = set_receive_buffer(
            self.sock, self.settings.receive_buffer_bytes, "rig_bridge")
        self._log_line(level, line)
        target = (self.settings.target_host, self.settings.target_port)
        self._lock = threading.Lock()
        self._log_lock = threading.Lock()
        self.core = BridgeCore(c, self.settings, self.session_id, lambda data: self.sock.sendto(data, target),
                               clock=time.monotonic)

        self._strain_pub = {t: self.create_publisher(JointState, strain_topic(t), LOCKSTEP_QOS) for t in TAILS}
        self._accel_pub = self.create_publisher(AccelStamped, BASE_ACCEL_TOPIC, LOCKSTEP_QOS)
        self._clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._strain_encoder = [JointStateEncoder(tag_frame(f"{t}_tail_gage", self.session_id), f"{t}_tail")
                                for t in TAILS]
        self._accel_encoder = AccelStampedEncoder(tag_frame("shaker_head", self.session_id))
        for t in TAILS:
            self.create_subscription(JointState, command_topic(t), lambda m, t=t: self._on_command(t, m),
                                     LOCKSTEP_QOS, raw=True)
        self.create_subscription(String, SEGMENTS_TOPIC, self._on_segment, LATCHED_QOS)
        self.create_subscription(Bool, ESTOP_TOPIC, self._on_estop_topic, 10)
        self.create_service(SetBool, ARM_SERVICE, self._on_arm)
        self.create_service(Trigger, ESTOP_SERVICE, self._on_estop)
        self.counters = {"bad_commands": 0, "foreign_commands": 0, "bad_segments": 0, "foreign_segments": 0}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._poll, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        refuse_undeclared_overrides(self)
        self.parameter_audit = guard_parameters(self)
        self._running = True
        self._receiver = threading.Thread(target=self._receive, name="rig_bridge_udp", daemon=True)
        self._receiver.start()
        for level, line in configure_realtime(self.settings.realtime_priority, self.settings.lock_memory,
                                              what="rig_bridge").lines:
            self._log_line(level, line)
        self.get_logger().info(f"bridge to the target at {target[0]}:{target[1]} (local port "
                               f"{self.sock.getsockname()[1]}), {c.sample_rate_hz:g} Hz, session {self.session_id}; "
                               f"outputs at 0 V until {ARM_SERVICE}")

    def _log_line(self, level: str, line: str) -> None:
        """A start-up line (info or warn; one call site per severity, see :meth:`_log_events`)."""
        if level == "info":
            self.get_logger().info(line)
        else:
            self.get_logger().warn(line)

    # -- the target ---------------------------------------------------------------------------
    def _receive(self) -> None:
        while self._running:
            try:
                data = self.sock.recv(protocol.MAX_DATAGRAM_BYTES + 1)
            except socket.timeout:
                continue
            except OSError:
                return
            with self._lock:
                sample = self.core.on_datagram(data, time.monotonic_ns())
            if sample is None:
                continue
            try:
                self._publish_sample(sample)
            except Exception:
                if self.context.ok():
                    raise
                return  # (the node is shutting down)
            self._log_events()

    def _publish_sample(self, sample) -> None:
        for i, t in enumerate(TAILS):
            self._strain_pub[t].publish(self._strain_encoder[i].encode(
                sample.t_ns, sample.strain_ue[i], sample.excitation_force_ue_per_s2[i]))
        self._accel_pub.publish(self._accel_encoder.encode(sample.t_ns, sample.base_accel_m_s2))
        if sample.k % self.clock_period_samples == 0:
            self._clock_pub.publish(encode_clock(sample.t_ns))

    def _poll(self) -> None:
        missing = "" if self.core.connected else self._graph_missing()
        with self._lock:
            self.core.poll(missing)
        self._log_events()

    def _graph_missing(self) -> str:
        """What the graph lacks before the run may start ("" = nothing): the plant simulator's start-up wait.

        Each awaited tail's controller (a publisher of its command topic) and, on each strain topic,
        ``min_strain_subscribers`` subscribers (the recorder among them): the target's sample 0 waits
        for them, so that a bag holds the run from its start (:meth:`BridgeCore.poll`).
        """
        missing = [f"the {t} controller" for t in self.core.settings.awaited_tails
                   if self.count_publishers(command_topic(t)) < 1]
        wanted = self.settings.min_strain_subscribers
        missing += [f"{wanted - n} subscriber(s) of {strain_topic(t)}" for t in TAILS
                    if (n := self._strain_pub[t].get_subscription_count()) < wanted]
        return ", ".join(missing)

    def _log_events(self) -> None:
        """Log the core's queued events and publish /diagnostics after a warning or an error.

        Called from the receiver thread and from the executor's callbacks: the queue is drained under
        the log lock (one drainer at a time, so the log keeps the core's order). One logging call per
        severity, each on its own line: rclpy keys a logger's state by its call site and refuses
        (ValueError, which killed the receiver thread and the executor's service callback, so that
        ``/rig/arm`` never answered) a second severity from the same line.
        """
        with self._log_lock:
            with self._lock:
                events = list(self.core.events)
                self.core.events.clear()
                gaps = list(self.core.gaps)
                self.core.gaps.clear()
            logger = self.get_logger()
            for level, text in events:
                if level == "error":
                    logger.error(text)
                elif level == "warn":
                    logger.warn(text)
                else:
                    logger.info(text)
        done = self.core.done and not self._reported_done
        if done:
            self.get_logger().info(self._run_account_line())
        gap_statuses = [gap_status(first, count, self.core.period_ns) for first, count in gaps]
        # (each gap is one of the warnings: a gap alone publishes its status only, not the whole account,
        # which would cost the receiver thread most where samples are being lost)
        if done or sum(level != "info" for level, _ in events) > len(gaps):
            self._reported_done = self._reported_done or done
            self._publish_diagnostics(gap_statuses)
        elif gap_statuses:
            self._publish_statuses(gap_statuses)

    def _run_account_line(self) -> str:
        """One line at the end of the run: its sample and loss counts and late commands (``key=value``).

        The run's account where a ``/diagnostics`` subscriber starved by the machine may have missed the
        last status (the benchmark reads it from the bridge's log).
        """
        drops = kernel_drops(self.sock)
        with self._lock:
            values = {**self.core.counters, **self.core.account.summary(), **self.counters}
        keys = ("samples", "lost_samples", "gaps", "duplicate_samples", "reordered_samples", "rt_samples",
                *(f"rt_late_{t}" for t in self.core.account.channels), "rt_late_answers", "commands_sent",
                "late_answers", "future_commands", "watchdog_right", "watchdog_left", *self.counters)
        return (RUN_ACCOUNT_PREFIX + " " + " ".join(f"{k}={values[k]}" for k in keys)
                + f" kernel_drops={'' if drops is None else drops}")

    # -- the graph ----------------------------------------------------------------------------
    def _on_command(self, tail: str, data: bytes) -> None:
        try:
            stamp, frame_id, _, voltage = decode_stamped_joint_state(data)
        except CdrError:
            self.counters["bad_commands"] += 1
            return
        if frame_session(frame_id) != self.session_id:
            self.counters["foreign_commands"] += 1
            return
        if voltage is None:
            self.counters["bad_commands"] += 1
            return
        with self._lock:
            self.core.on_command(tail, stamp, voltage, time.monotonic_ns())  # (the limiter takes NaN, inf)

    def _on_segment(self, msg: String) -> None:
        try:
            segment = decode_segment(msg.data)
        except ConfigError:
            self.counters["bad_segments"] += 1
            return
        if segment.session_id != self.session_id:
            self.counters["foreign_segments"] += 1
            return
        with self._lock:
            self.core.forward_segment(msg.data)

    def _on_arm(self, request, response):
        with self._lock:
            response.success, response.message = self.core.arm() if request.data else self.core.estop("disarm")
        self._log_events()
        return response

    def _on_estop(self, request, response):
        with self._lock:
            response.success, response.message = self.core.estop(f"{ESTOP_SERVICE} service")
        self._log_events()
        return response

    def _on_estop_topic(self, msg: Bool) -> None:
        if msg.data:
            with self._lock:
                self.core.estop(f"{ESTOP_TOPIC} topic")
            self._log_events()

    def _publish_diagnostics(self, extra: list | None = None) -> None:
        """The bridge's status (and ``extra`` statuses: the gaps drained with the events that triggered it)."""
        drops = kernel_drops(self.sock)  # (reads /proc: outside the lock the receiver takes)
        with self._lock:
            values = {**self.core.summary(), **self.counters, "kernel_drops": "" if drops is None else drops,
                      "receive_buffer_granted_bytes": self.receive_buffer_granted_bytes}
            error, connected, armed, done = self.core.error, self.core.connected, self.core.armed, self.core.done
            t_ns = max(self.core.last_k, 0) * self.core.period_ns
        if error:
            level, message = DiagnosticStatus.ERROR, error
        elif done:
            level, message = DiagnosticStatus.OK, "run ended (duration_s)" + ("" if not armed else ", ramping to 0 V")
        elif not connected:
            level, message = DiagnosticStatus.WARN, "waiting for the target"
        else:
            level, message = DiagnosticStatus.OK, "armed" if armed else "connected, disarmed (0 V)"
        status = DiagnosticStatus(level=level, name=STATUS_NAME, message=message, hardware_id="twin_tail_rig",
                                  values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        self._publish_statuses([status, *(extra or ())], t_ns)

    def _publish_statuses(self, statuses: list, t_ns: int | None = None) -> None:
        """One ``/diagnostics`` message of ``statuses``, stamped ``t_ns`` (default: the newest sample's time)."""
        if t_ns is None:
            with self._lock:
                t_ns = max(self.core.last_k, 0) * self.core.period_ns
        msg = DiagnosticArray(status=statuses)
        msg.header.stamp = stamp_from_ns(t_ns)
        try:
            self._diag_pub.publish(msg)
        except Exception:
            if self.context.ok():
                raise

    def destroy_node(self):
        """Stop the receiver thread and close the socket, then destroy the node."""
        self._running = False
        self._receiver.join(timeout=1.0)
        self.sock.close()
        return super().destroy_node()


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_rig_bridge tail_rig_bridge``."""
    raise SystemExit(run_node("rig_bridge", RigBridgeNode, args, exit_code=_exit_code))


def _exit_code(node: RigBridgeNode) -> int | None:
    """0 once a run with ``shutdown_when_done`` has ended with its outputs at 0 V and disarmed, else None."""
    if node.shutdown_when_done and node.core.done and not node.core.armed and node._reported_done:
        return 0
    return None


if __name__ == "__main__":
    main()
