"""tail_controller: one tail's controller node (run one per tail, in its namespace).

Thin: the per-sample computation is :class:`tail_controllers.core.TailControllerCore`,
the same object the ROS-free simulation runs. The node first waits for the
rig description (``/rig/description``, latched): the rig's sample rate and
acquisition filter are the rig's facts, and the core's discrete laws and
estimators are built for them. Started with ``sample_rate_hz`` other than 0
and another rate on the rig, it refuses to run (one line naming both, exit
code 2). Only then does it join the loop: relative to its namespace
(``/right_tail`` or ``/left_tail``) the node

* subscribes ``strain`` and answers each sample on ``command`` with a
  command stamped with that sample's time (the rig's lockstep contract); a
  sample received again (the plant re-sends an unanswered sample) is answered
  with the same command without stepping the law again;
* subscribes ``/excitation/segments`` (transient local): the program's
  ``controller`` events and the excitation frequency. A sample is answered
  only once a segment covering its stamp has arrived, so an event is applied
  at exactly the first sample at or after its time, whatever the arrival
  order of the two topics; a sample waits at most ``segment_wait_s`` (then it
  is answered and the node stops waiting until a segment arrives again: a
  rig without a generator is never held up);
* publishes ``power`` (``geometry_msgs/Vector3Stamped``, stamped with the
  sample: ``x`` instantaneous power P = V C dV/dt, ``y`` mean |P| and ``z``
  peak |P| over ``power.window_s``, all in W) every
  ``power.publish_every_samples`` samples;
* serves ``enable`` (``std_srvs/SetBool``): the law's output on/off, ramped
  over ``transfer_time_s`` (bumpless), the ``enabled`` parameter follows;
* publishes ``/diagnostics``: saturation time, amplitude and slew limit hits,
  invalid samples, watchdog trips, power, events -- periodically and at once
  when an invalid sample or a watchdog trip occurs;
* takes its samples and publishes its commands and power as serialized bytes
  (:mod:`tail_common.cdr`: the same messages, without rclpy's per-field
  conversion), and with ``realtime_priority`` / ``lock_memory`` (a real-time
  rig; the bring-up sets them from a real-time plant) runs its threads under
  SCHED_FIFO with its memory locked (:mod:`tail_common.realtime_os`);
* runs the watchdog on the wall clock: when no strain has arrived for
  ``safety.watchdog_timeout_s`` (of the node's own running time: a stall of its
  process does not count, :mod:`tail_common.supervision`) it ramps the drive to
  0 V at the slew limit, one command per sample period, each stamped 1 ns after
  the last sample it answered (commands after that sample, answering none: a
  lockstep plant counts them and marks its run invalid, a rig bridge applies
  them); when strain returns the law resumes from wherever the ramp got;
* accepts a sample only from its own rig (the session id in the frame, bound
  from the first rig description or the ``session_id`` parameter) and only as
  the next sample: on the rig's sample grid, after the last one, at most
  ``safety.watchdog_timeout_s`` ahead (a larger gap means the loop was dead:
  after a watchdog trip the next sample starts a new sequence). Anything else
  -- a foreign, off-grid, stale or far-future sample -- is dropped and counted
  (``/diagnostics`` WARN), never answered and never taken as a sign of life;
* refuses to start (one line, exit code 2) when its safety limits exceed the
  rig's hardware limits (the rig description's ``max_pzt_*``).

Parameters: :class:`~tail_controllers.settings.ControllerSetup` (read-only)
and :class:`~tail_controllers.settings.ControllerSettings` (changeable while
running). A change is validated completely in the on-set callback -- the new
law, estimator or tracker is built there (:meth:`TailControllerCore.prepare`),
so a value the law cannot run with is refused with its reason and the running
law stays -- and applied in the post-set callback (rclpy's design: on-set
validates without side effects, post-set applies). Every applied change is
logged.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool

from tail_common.actuator_limits import check_within_limits
from tail_common.cdr import CdrError, JointStateEncoder, Vector3StampedEncoder, decode_stamped_joint_state
from tail_common.config import flatten, to_mapping
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, load_plant_parameters
from tail_common.realtime_os import configure_realtime
from tail_common.rig_description import RigDescription, check_rate_matches
from tail_common.ros.description import subscribe_rig_description
from tail_common.ros.node_main import run_node
from tail_common.ros.parameter_guard import guard_parameters
from tail_common.ros.parameters import config_from_node, declare_config, declare_value, refuse_undeclared_overrides
from tail_common.ros.qos import LATCHED_QOS, LOCKSTEP_QOS
from tail_common.ros.stamps import stamp_from_ns
from tail_common.segments import decode
from tail_common.session import check_session_id, frame_session, tag_frame
from tail_common.supervision import SilenceTimer
from tail_common.topics import SEGMENTS_TOPIC

from .core import TailControllerCore
from .safety import Watchdog
from .settings import ControllerSettings, ControllerSetup, default_settings, default_setup, with_parameters

__all__ = ["TailControllerNode", "tail_from_namespace", "main"]

#: Least wall time between two /diagnostics published at once for new invalid samples.
URGENT_DIAGNOSTICS_MIN_PERIOD_S = 0.1


def tail_from_namespace(namespace: str) -> str | None:
    """``'/right_tail'`` -> ``'right'``; None if the namespace names no tail."""
    leaf = namespace.rstrip("/").rsplit("/", 1)[-1]
    for tail in TAILS:
        if leaf == f"{tail}_tail":
            return tail
    return None


class TailControllerNode(Node):
    """Answers each strain sample of its tail with a stamped, safety-limited command (module docstring)."""

    def __init__(self, *, wall_clock=time.monotonic, **kwargs):
        super().__init__("tail_controller", **kwargs)
        self._wall = wall_clock  # monotonic seconds: every wall-clock decision of the node reads it
        tail = declare_value(self, "tail", "", "right or left; empty = from the namespace", read_only=True)
        self.tail = tail or tail_from_namespace(self.get_namespace())
        if self.tail not in TAILS:
            raise ConfigError(
                f"tail = {tail!r} and namespace {self.get_namespace()!r} name no tail; "
                "run in namespace /right_tail or /left_tail, or set tail:=right|left"
            )
        model_file = declare_value(self, "model_file", "", "plant parameter file the defaults come from; "
                                   "empty = the shipped one", read_only=True)
        self.expected_sample_rate_hz = float(declare_value(
            self, "sample_rate_hz", 0.0, "rig sample rate this controller is started for; 0 = the rig's (from its "
            "description); another rate than the rig's is refused", read_only=True))
        self.session_id = declare_value(self, "session_id", "", "rig session this controller serves; empty = the "
                                        "session of the first rig description received", read_only=True)
        if self.session_id:
            check_session_id(self.session_id)
        plant = load_plant_parameters(model_file or None)
        declare_config(self, "", default_setup(self.tail, plant), read_only=True)
        declare_config(self, "", default_settings(self.tail, plant), read_only=False)
        self.setup: ControllerSetup = config_from_node(self, "", ControllerSetup)
        self._settings: ControllerSettings = config_from_node(self, "", ControllerSettings)
        self._runtime_names = set(flatten(to_mapping(self._settings)))
        self.core: TailControllerCore | None = None
        self.rig: RigDescription | None = None
        self._proposed = None  # (parameter names and values, Reconfiguration) validated by on-set
        self.fatal_error: ConfigError | None = None  # a configuration error met in a callback: the process ends
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._command = JointState(name=[f"{self.tail}_tail"])
        self._command.header.frame_id = f"{self.tail}_tail_pzt"
        # Samples come in, and commands and power go out, as serialized bytes (tail_common.cdr); the command
        # frame carries the session (set with the rig description).
        self._command_encoder = JointStateEncoder(f"{self.tail}_tail_pzt", f"{self.tail}_tail", position=False)
        self._command_bytes = b""
        self._power_encoder = Vector3StampedEncoder(f"{self.tail}_tail_pzt")
        self._last_stamp_ns: int | None = None
        self._pending: list[tuple[int, float]] = []  # (stamp ns, strain ue) waiting for their segment
        self._segment_wait = SilenceTimer(clock=self._wall)
        self._awaiting_segments = True
        self._watchdog = Watchdog(self.setup.safety.watchdog_timeout_s)
        self._reacquire = True  # the next valid sample of the session starts a sequence (at start, after a trip)
        self._ramp_timer = None
        self.counters = {"stale_samples": 0, "bad_segments": 0, "segment_wait_timeouts": 0,
                         "bad_rig_descriptions": 0, "foreign_samples": 0, "unexpected_samples": 0,
                         "foreign_segments": 0, "bad_samples": 0}
        self._reported = (0, 0)  # (invalid samples, applied events) already reported
        self._last_urgent = 0.0
        self._description_sub = subscribe_rig_description(self, self._on_rig_description)
        refuse_undeclared_overrides(self)
        self.parameter_audit = guard_parameters(self)  # (rig facts read-only; who changed what, logged)
        self.get_logger().info(f"{self.tail} tail: waiting for the rig description")
        self._configure_realtime()

    def _configure_realtime(self) -> None:
        """SCHED_FIFO and locked memory when the setup asks (a real-time rig); a warning where the OS refuses."""
        report = configure_realtime(self.setup.realtime_priority, self.setup.lock_memory,
                                    what=f"{self.tail} controller")
        for level, line in report.lines:
            (self.get_logger().info if level == "info" else self.get_logger().warn)(line)

    def _on_rig_description(self, description: RigDescription | None, error: str | None) -> None:
        """Build the core for the rig's sample rate and filter, then join the loop (once)."""
        if description is None:
            self.counters["bad_rig_descriptions"] += 1
            self.get_logger().error(f"rejected rig description: {error}")
            return
        if self.session_id and description.session_id != self.session_id:
            self.counters["bad_rig_descriptions"] += 1
            self.get_logger().warn(f"ignored the rig description of session {description.session_id} "
                                   f"({description.source}): this controller serves session {self.session_id}")
            return
        if self.rig is not None:
            if description != self.rig:
                self.counters["bad_rig_descriptions"] += 1
                self.get_logger().error(f"ignored a second rig description (session {description.session_id}); "
                                        f"running for session {self.rig.session_id}")
            return
        try:
            check_rate_matches(self.expected_sample_rate_hz, description, f"the {self.tail} controller")
            check_within_limits(self.setup.safety.voltage_limit_v, self.setup.safety.slew_limit_v_per_s,
                                description.max_pzt_voltage_v, description.max_pzt_slew_v_per_s,
                                f"the {self.tail} controller (rig {description.source}, session "
                                f"{description.session_id})")
            core = TailControllerCore(self.tail, self.setup, self._settings, description)
        except ConfigError as err:  # (ends the process in one line, exit code 2: tail_common.ros.node_main)
            self.fatal_error = err
            return
        self.rig = description
        self.core = core
        self.session_id = description.session_id
        self._command.header.frame_id = tag_frame(f"{self.tail}_tail_pzt", self.session_id)
        self._command_encoder = JointStateEncoder(self._command.header.frame_id, f"{self.tail}_tail", position=False)
        self._period_ns = description.sample_period_ns
        # A sample further ahead than the watchdog time is no next sample: the loop was dead in between.
        self._max_gap_ns = max(self._period_ns, int(self.setup.safety.watchdog_timeout_s * 1e9))
        self._pub = self.create_publisher(JointState, "command", LOCKSTEP_QOS)
        self._power_pub = self.create_publisher(Vector3Stamped, "power", 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(String, SEGMENTS_TOPIC, self._on_segment, LATCHED_QOS)
        self.parameter_audit.audit(self.create_service(SetBool, "enable", self._on_enable))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._join_timer = self.create_timer(0.05, self._join_loop, clock=steady)
        self._join_loop()
        self.create_timer(min(0.05, self.setup.safety.watchdog_timeout_s / 10.0), self._tick, clock=steady)
        self.create_timer(self.setup.diagnostics_period_s, self._publish_diagnostics, clock=steady)
        self.get_logger().info(f"{self.tail} tail: law {self.core.settings.law}, "
                               f"{'enabled' if self.core.settings.enabled else 'disabled'}, "
                               f"{description.sample_rate_hz:g} Hz (session {description.session_id}), "
                               f"limits +/-{self.setup.safety.voltage_limit_v:g} V, "
                               f"{self.setup.safety.slew_limit_v_per_s:g} V/s")

    def _join_loop(self) -> None:
        """Subscribe to the strain once the command topic has its ``min_command_subscribers`` (once)."""
        if self._pub.get_subscription_count() < self.setup.min_command_subscribers:
            return
        self.destroy_timer(self._join_timer)
        self.create_subscription(JointState, "strain", self._on_strain, LOCKSTEP_QOS, raw=True)

    @property
    def settings(self) -> ControllerSettings:
        """The settings in force (the core's once it runs)."""
        return self.core.settings if self.core is not None else self._settings

    # -- parameters and the enable service ------------------------------------------------
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a proposed change completely (no side effects): build what it needs, keep it for post-set."""
        changes = {p.name: p.value for p in params if p.name in self._runtime_names}
        self._proposed = None
        if not changes:
            return SetParametersResult(successful=True)
        try:
            settings = with_parameters(self.settings, changes, self.setup)
            change = self.core.prepare(settings) if self.core is not None and settings != self.settings else None
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._proposed = (changes, settings, change)
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply the change on-set validated (post-set: the parameters are set)."""
        proposed, self._proposed = self._proposed, None
        changes = {p.name: p.value for p in params if p.name in self._runtime_names}
        if proposed is None or proposed[0] != changes:
            return
        _, settings, change = proposed
        if settings == self.settings:
            return
        if self.core is None:
            self._settings = settings
        else:
            self.core.apply(change)
        self.get_logger().info("parameters set: " + ", ".join(f"{k} = {v!r}" for k, v in sorted(changes.items())))

    def _mirror_parameters(self) -> None:
        """Make the ROS parameters show the core's settings (after a program event or the service)."""
        wanted = flatten(to_mapping(self.core.settings))
        changed = [Parameter(name, value=value) for name, value in wanted.items()
                   if self.get_parameter(name).value != value]
        if changed:
            self.set_parameters(changed)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.core.set_enabled(request.data)
        self.get_logger().info(f"enable service: {'enabled' if request.data else 'disabled'}")
        self._mirror_parameters()
        response.success = True
        response.message = (f"{self.tail} controller {'enabled' if request.data else 'disabled'} "
                            f"(ramp {self.core.settings.transfer_time_s:g} s)")
        return response

    # -- inputs ---------------------------------------------------------------------------
    def _on_segment(self, msg: String) -> None:
        try:
            segment = decode(msg.data)
        except ConfigError as err:
            self.counters["bad_segments"] += 1
            self.get_logger().error(f"rejected excitation segment: {err}", throttle_duration_sec=5.0)
            return
        if segment.session_id != self.session_id:
            self.counters["foreign_segments"] += 1
            self.get_logger().warn(f"ignored excitation segment {segment.index} of session {segment.session_id!r}: "
                                   f"this controller serves session {self.session_id}", throttle_duration_sec=5.0)
            return
        try:
            self.core.push_segment(segment)
        except ConfigError as err:
            self.get_logger().error(str(err))
            self._publish_diagnostics()
        self._awaiting_segments = True
        self._drain(force=False)

    def _on_strain(self, data: bytes) -> None:
        try:
            stamp_ns, frame_id, strain, _ = decode_stamped_joint_state(data)
        except CdrError:
            self.counters["bad_samples"] += 1  # (not a JointState of the rig's layout)
            return
        if not self._expected(stamp_ns, frame_id):
            return
        now = self._wall()
        self._watchdog.feed(now)
        strain = math.nan if strain is None else strain
        if stamp_ns == self._last_stamp_ns:
            self._pub.publish(self._command_bytes)
            return
        newest = self._pending[-1][0] if self._pending else self._last_stamp_ns
        if newest is not None and stamp_ns <= newest:
            return  # a re-send of the sample that is waiting for its segment
        if not self._pending and (not self._awaiting_segments or self.core.covers(stamp_ns)):
            self._answer(stamp_ns, strain)  # the usual case: nothing waiting, the segment is here
            return
        if not self._pending:
            self._segment_wait.restart(now)
        self._pending.append((stamp_ns, strain))
        self._drain(force=False)

    def _expected(self, stamp_ns: int, frame_id: str) -> bool:
        """True for a sample of this rig's session that may be the next one (module docstring); else counted."""
        if frame_session(frame_id) != self.session_id:
            self.counters["foreign_samples"] += 1
            return False
        if stamp_ns < 0 or stamp_ns % self._period_ns:
            self.counters["bad_samples"] += 1  # (not on the rig's sample grid)
            return False
        newest = self._pending[-1][0] if self._pending else self._last_stamp_ns
        if newest is None or self._reacquire:
            # The first sample, or the first after a watchdog trip: a new sequence starts here (an earlier stamp
            # than the last one too -- a sample that captured the sequence from the future is forgotten).
            self._reacquire = False
            if newest is not None and stamp_ns <= newest:
                self._pending = []
                self._last_stamp_ns = None
            return True
        if stamp_ns < newest:
            self.counters["stale_samples"] += 1
            return False
        if stamp_ns - newest > self._max_gap_ns:
            self.counters["unexpected_samples"] += 1
            return False
        return True

    def _drain(self, force: bool) -> None:
        """Answer the waiting samples whose segment has arrived (all of them with ``force``)."""
        while self._pending:
            stamp_ns, strain = self._pending[0]
            if not force and self._awaiting_segments and not self.core.covers(stamp_ns):
                return
            self._pending.pop(0)
            self._segment_wait.restart()
            self._answer(stamp_ns, strain)

    def _answer(self, stamp_ns: int, strain: float) -> None:
        self._stop_ramp()
        voltage = self.core.step(stamp_ns, strain)
        self._command_bytes = self._command_encoder.encode(stamp_ns, effort=voltage)
        self._last_stamp_ns = stamp_ns
        self._pub.publish(self._command_bytes)
        core = self.core
        if core.samples % self.setup.power.publish_every_samples == 0:
            power = core.power
            self._power_pub.publish(self._power_encoder.encode(stamp_ns, power.power_w, power.mean_abs_power_w,
                                                               power.peak_power_w))
        if (core.safety.invalid_samples, core.applied_events) != self._reported:
            self._report_news()

    def _report_news(self) -> None:
        invalid, applied = self._reported
        core = self.core
        if core.applied_events != applied:
            self.get_logger().info(f"applied controller event(s) at t = {self._last_stamp_ns * 1e-9:.4f} s: "
                                   f"law {core.settings.law}, {'enabled' if core.settings.enabled else 'disabled'}")
            self._mirror_parameters()
        if core.safety.invalid_samples != invalid:
            now = time.monotonic()
            if now - self._last_urgent < URGENT_DIAGNOSTICS_MIN_PERIOD_S:
                return  # reported again at the next chance
            self._last_urgent = now
            self.get_logger().warn(f"invalid strain sample (NaN, inf or beyond +/-{self.setup.safety.max_strain_ue:g} "
                                   f"ue): commanding 0 V ({core.safety.invalid_samples} so far)")
            self._publish_diagnostics()
        self._reported = (core.safety.invalid_samples, core.applied_events)

    # -- wall-clock supervision -------------------------------------------------------------
    def _tick(self) -> None:
        now = self._wall()
        if self._pending and self._segment_wait.elapsed(now) >= self.setup.segment_wait_s:
            self.counters["segment_wait_timeouts"] += 1
            t_s = self._pending[0][0] * 1e-9
            self.get_logger().warn(f"no excitation segment covers t = {t_s:.4f} s after "
                                   f"{self.setup.segment_wait_s:g} s: answering without it")
            self._awaiting_segments = False
            self._drain(force=True)
        if self._watchdog.expired(now):
            self.core.watchdog_trip()
            self._reacquire = True
            if self._last_stamp_ns is not None:  # (before the first answer the actuator is at 0 V already)
                self._ramp_timer = self.create_timer(self.core.period_s, self._ramp_step,
                                                     clock=Clock(clock_type=ClockType.STEADY_TIME))
                self._ramp_step()
            self.get_logger().warn(f"no strain for {self.setup.safety.watchdog_timeout_s:g} s: ramping to 0 V at "
                                   f"{self.setup.safety.slew_limit_v_per_s:g} V/s")
            self._publish_diagnostics()

    def _ramp_step(self) -> None:
        """One command of the watchdog's way to 0 V (one slew step), stamped 1 ns after the last sample."""
        voltage = self.core.watchdog_ramp()
        zero = JointState(name=list(self._command.name), effort=[voltage])
        zero.header.frame_id = self._command.header.frame_id
        zero.header.stamp = stamp_from_ns(self._last_stamp_ns + 1)
        self._pub.publish(zero)
        if voltage == 0.0:
            self._stop_ramp()

    def _stop_ramp(self) -> None:
        if self._ramp_timer is not None:
            self.destroy_timer(self._ramp_timer)
            self._ramp_timer = None

    def _publish_diagnostics(self) -> None:
        status = self.core.status()
        s = self.core.safety
        if self._watchdog.tripped:
            level, message = DiagnosticStatus.ERROR, "strain stopped: 0 V (watchdog)"
        elif s.invalid_samples or self.core.rejected_events or any(
                self.counters[k] for k in ("bad_segments", "foreign_segments", "foreign_samples", "unexpected_samples",
                                           "stale_samples", "bad_samples")):
            level, message = DiagnosticStatus.WARN, "invalid strain or rejected samples/events/segments; see counters"
        elif s.amplitude_limit_hits:
            level, message = DiagnosticStatus.WARN, "voltage limited; see saturation_time_s"
        else:
            level, message = DiagnosticStatus.OK, "running"
        values = {**status, **self.counters, "voltage_limit_v": self.setup.safety.voltage_limit_v,
                  "session_id": self.session_id, "stalls": self._watchdog.stalls,
                  "longest_stall_s": f"{self._watchdog.longest_stall_s:.3f}"}
        msg = DiagnosticArray(status=[DiagnosticStatus(
            level=level, name=f"tail_controller: {self.tail}", message=message, hardware_id=f"{self.tail}_tail_pzt",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])])
        if self._last_stamp_ns is not None:
            msg.header.stamp = stamp_from_ns(self._last_stamp_ns)
        self._diag_pub.publish(msg)


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_controllers tail_controller``."""
    raise SystemExit(run_node("tail_controller", TailControllerNode, args))


if __name__ == "__main__":
    main()
