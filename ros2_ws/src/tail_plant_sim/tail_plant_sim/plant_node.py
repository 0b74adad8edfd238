"""plant_simulator: the simulated rig as a ROS 2 node (thin: the science is in rig.py).

Lockstep (default, deterministic): publish sample k (each tail's strain, the
base acceleration, and /clock), wait for every awaited controller's command
stamped t_k, then integrate [t_k, t_k+1) with those voltages held. A sample
that gets no answer is re-sent every ``resend_period_s`` (controllers answer
a repeated stamp with the same command); after ``command_timeout_s`` the
plant counts a timeout, holds that tail's last command and stops waiting for
it until it answers again -- a dead controller slows nothing down and hangs
nothing. The plant also waits when no excitation segment covers t_k.

Pacing (``pacing_subscribers``, lockstep): subscribers that must see every
sample but answer none -- a bag recorder when no controller is in the loop --
acknowledge the samples they have taken on ``/rig/sample_ack``; the plant
never runs more than ``pacing_window_samples`` ahead of the slowest of them
(back-pressure instead of a round trip per sample; the window is below the
subscribers' history depth, so a sample can never be overwritten before it
is taken). A pacing subscriber that leaves the graph is no longer waited for
(logged, counted as ``pacing_lost``).

Real time: the plant runs on a sample clock (:class:`tail_common.realtime.SampleClock`):
sample k is published when it is due, and the interval [t_k, t_k+1) is
integrated at the next sample instant with the commands that answered sample k
by then; a command that has not is late -- the previous one is held -- and is
counted. :class:`tail_common.realtime.LoopAccount` keeps, per sample, whether the
commands arrived in time, the latency histogram (sample published -> command
received), deadline misses and the longest stall, on ``/diagnostics``. With no
late command a real-time run gives the lockstep run's samples. The plant asks the
OS for SCHED_FIFO at ``realtime_priority`` and locked memory
(:mod:`tail_common.realtime_os`) and logs what it got.

Fail-safe (the plant drives the actuators, so it has the last word):

* every voltage it applies passes the rig's hardware limits
  (:class:`tail_common.actuator_limits.ActuatorLimiter`: amplitude, and slew per
  sample of the rig's clock), whatever a command asked for; what exceeded them
  is counted;
* a tail whose controller stopped answering (a lockstep timeout -- ``startup_timeout_s``
  for its first answer, ``command_timeout_s`` after --, no command in
  real time for ``command_timeout_s``, or no controller at start) is driven to
  0 V -- ramped at the slew limit by the same limiter -- never held at its
  last command;
* in lockstep, every wall-clock fallback (starting without a controller, a
  command or excitation timeout, a controller's watchdog ramp, two different
  answers to one sample) makes the run **invalid**: its samples are no longer
  the deterministic ones. The reason is logged at once, on ``/diagnostics``
  (``lockstep_valid``, ``invalid_reason``) and in the run's last line, and
  with ``shutdown_when_done`` the process exits with code 4. Waits are
  measured only while the plant runs (:mod:`tail_common.supervision`): a stall
  of its own process is counted, not taken for a silent controller;
* commands, segments and rig descriptions of another session are dropped and
  counted; a plant that sees a rig on its domain that started before it
  refuses to start (one line, exit code 2).
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from tail_common.acquisition import STANDARD_GRAVITY_M_S2
from tail_common.actuator_limits import ActuatorLimiter
from tail_common.cdr import (
    AccelStampedEncoder,
    CdrError,
    JointStateEncoder,
    decode_header,
    decode_stamped_joint_state,
    encode_clock,
)
from tail_common.errors import ConfigError, EscapeFault
from tail_common.parameters import TAILS, PlantParameters, load_plant_parameters
from tail_common.realtime import LoopAccount, SampleClock
from tail_common.realtime_os import configure_realtime
from tail_common.ros.description import publish_rig_description, subscribe_rig_description
from tail_common.ros.node_main import run_node
from tail_common.ros.parameter_guard import guard_parameters
from tail_common.ros.parameters import config_from_node, declare_config, declare_value, refuse_undeclared_overrides
from tail_common.ros.qos import LATCHED_QOS, LOCKSTEP_QOS
from tail_common.ros.stamps import stamp_from_ns
from tail_common.segments import decode
from tail_common.session import check_session_id, frame_session, tag_frame
from tail_common.supervision import SilenceTimer
from tail_common.topics import BASE_ACCEL_TOPIC, SAMPLE_ACK_TOPIC, SEGMENTS_TOPIC, command_topic, strain_topic
from tail_model.rig import RigConfig, RigSimulator, describe, load_rig_config, new_session_id

from .settings import STATUS_NAME, PlantNodeSettings

__all__ = ["PlantSimulatorNode", "main"]


class PlantSimulatorNode(Node):
    """The rig: publishes samples, takes commands, integrates; see the module docstring."""

    def __init__(self, *, wall_clock=time.monotonic, **kwargs):
        super().__init__("plant_simulator", **kwargs)
        self._wall = wall_clock  # monotonic seconds: every wall-clock decision of the node reads it
        model_file = declare_value(self, "model_file", "", "plant parameter file; empty = the shipped identified set",
                                   read_only=True)
        rig_file = declare_value(self, "rig_file", "", "rig file; empty = the shipped rig.yaml", read_only=True)
        session_id = declare_value(self, "session_id", "", "names this run of the rig in its description; "
                                   "empty = a random one", read_only=True)
        declare_config(self, "model", load_plant_parameters(model_file or None))
        declare_config(self, "rig", load_rig_config(rig_file or None))
        declare_config(self, "", PlantNodeSettings())
        self.params: PlantParameters = config_from_node(self, "model", PlantParameters)
        self.rig_config: RigConfig = config_from_node(self, "rig", RigConfig)
        self.settings: PlantNodeSettings = config_from_node(self, "", PlantNodeSettings)
        self.rig = RigSimulator(self.params, self.rig_config)
        # The rig's facts (rate, acquisition filter, full scale, clamped tail, limits), latched for every node.
        self.description = describe(self.rig_config, check_session_id(session_id) if session_id else new_session_id(),
                                    started_unix_ns=time.time_ns())
        self.session_id = self.description.session_id
        self._description_pub = publish_rig_description(self, self.description)
        self.limiter = ActuatorLimiter(self.rig_config.max_pzt_voltage_v, self.rig_config.max_pzt_slew_v_per_s,
                                       self.rig_config.sample_period_ns * 1e-9, len(TAILS))
        self._n_samples = int(round(self.settings.duration_s * self.rig_config.sample_rate_hz)) or None

        self._strain_pub = {t: self.create_publisher(JointState, strain_topic(t), LOCKSTEP_QOS) for t in TAILS}
        self._accel_pub = self.create_publisher(AccelStamped, BASE_ACCEL_TOPIC, LOCKSTEP_QOS)
        self._clock_pub = self.create_publisher(ClockMsg, "/clock", 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # Samples go out, and commands come in, as serialized bytes (tail_common.cdr: rclpy's message
        # objects cost most of a step).
        self._command_sub = {
            t: self.create_subscription(JointState, command_topic(t), lambda m, t=t: self._on_command(t, m),
                                        LOCKSTEP_QOS, raw=True)
            for t in TAILS
        }
        self.create_subscription(String, SEGMENTS_TOPIC, self._on_segment, LATCHED_QOS)
        self._descriptions_sub = subscribe_rig_description(self, self._on_rig_description)

        # The frames carry the session (tail_common.session).
        self._strain_encoder = [JointStateEncoder(tag_frame(f"{t}_tail_gage", self.session_id), f"{t}_tail")
                                for t in TAILS]
        self._accel_encoder = AccelStampedEncoder(tag_frame("shaker_head", self.session_id))
        self._sample_ns = 0
        self._sample_bytes: tuple[bytes, ...] = ()
        self._acked: dict[str, int] = {}  # pacing subscriber -> newest sample it acknowledged
        self._pacing = self.settings.pacing_subscribers
        if self._pacing:
            self._ack_sub = self.create_subscription(Header, SAMPLE_ACK_TOPIC, self._on_ack, LOCKSTEP_QOS, raw=True)

        # Lockstep bookkeeping.
        self._present = {t: t in self.settings.awaited_tails for t in TAILS}
        self._answer: dict[str, float] = {}
        self._target = [0.0, 0.0]  # what each tail is driven towards (the limiter gives the applied voltage)
        self._applied_answer: dict[str, tuple[int, float]] = {}  # tail -> (stamp, voltage) of the last answer used
        self._last_answered_ns = {t: -1 for t in TAILS}
        self._published_k = -1
        self._wait = SilenceTimer(clock=self._wall)  # waiting for answers or a segment (stalls do not count)
        self._command_silence = {t: SilenceTimer(clock=self._wall) for t in TAILS}  # real time: per tail
        self._last_send = 0.0
        self.counters = {
            "command_timeouts_right": 0, "command_timeouts_left": 0, "stale_commands": 0,
            "late_commands": 0, "resends": 0, "excitation_timeouts": 0, "bad_segments": 0, "pacing_lost": 0,
            "bad_commands": 0, "foreign_commands": 0, "foreign_segments": 0, "foreign_rigs": 0,
            "conflicting_commands": 0, "watchdog_commands_right": 0, "watchdog_commands_left": 0,
        }
        self.invalid_reason: str | None = None  # lockstep: why the samples are no longer the deterministic ones
        self.state = "starting"
        self.fault: EscapeFault | None = None
        self.done = False
        self._started_wall = 0.0
        self._finished_wall = 0.0
        self._rate_mark = (self._wall(), 0)
        self._steps_per_s = 0.0

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Free-running bursts (nobody to wait for) yield to the executor through this timer.
        self._yield_timer = self.create_timer(0.0005, self._resume, clock=steady, autostart=False)
        self._watch_timer = self.create_timer(min(0.05, self.settings.resend_period_s / 2.0), self._watchdog,
                                              clock=steady)
        self.create_timer(self.settings.diagnostics_period_s, self._publish_diagnostics, clock=steady)
        if self.settings.mode == "realtime":
            self._rt_clock = SampleClock(self.rig.period_ns)
            self._rt_account = LoopAccount(self.settings.awaited_tails, self.rig.period_ns)
            self._rt_timer = self.create_timer(self.rig_config.sample_rate_hz ** -1, self._realtime_tick,
                                               clock=steady, autostart=False)
            self._configure_realtime()
        self._startup_deadline = self._wall() + self.settings.startup_timeout_s
        refuse_undeclared_overrides(self)
        self.parameter_audit = guard_parameters(self)  # (every parameter a rig fact: read-only after start)
        self.get_logger().info(
            f"{self.settings.mode} at {self.rig_config.sample_rate_hz:g} Hz; waiting for controllers "
            f"{', '.join(self.settings.awaited_tails) or 'none'}"
            f"{' and the excitation program' if self.settings.wait_for_excitation else ''}"
        )

    # -- start-up -----------------------------------------------------------------------
    def _ready(self) -> bool:
        for t in self.settings.awaited_tails:
            if self._command_sub[t].get_publisher_count() < 1 or self._strain_pub[t].get_subscription_count() < 1:
                return False
        for t in TAILS:
            if self._strain_pub[t].get_subscription_count() < self.settings.min_strain_subscribers:
                return False
        if self._pacing and self._ack_sub.get_publisher_count() < self._pacing:
            return False
        return not (self.settings.wait_for_excitation and self.rig.current_segment() is None)

    def _start(self) -> None:
        missing = [t for t in self.settings.awaited_tails if self._command_sub[t].get_publisher_count() < 1]
        for t in missing:
            self._present[t] = False
            self.counters[f"command_timeouts_{t}"] += 1
        if missing:
            self.get_logger().warn(
                f"no {' or '.join(missing)} controller after {self.settings.startup_timeout_s:g} s: "
                "starting without it, holding 0 V")
            self._invalidate(f"started without the {' and '.join(missing)} controller")
        if self.rig.current_segment() is None:
            if self.settings.wait_for_excitation:
                self.get_logger().warn("no excitation program received: starting with zero excitation")
            self.rig.hold_excitation()
        self.state = "running"
        self._started_wall = self._wall()
        self._wait.restart(self._started_wall)
        for timer in self._command_silence.values():
            timer.restart(self._started_wall)
        self._rate_mark = (self._started_wall, self.rig.k)
        if self.settings.mode == "realtime":
            self._rt_clock.start(self.rig.k)
            self._publish_sample()
            self._rt_account.published(self.rig.k, time.monotonic_ns(), self._rt_clock.due_ns(self.rig.k))
            self._rt_timer.reset()
        else:
            self._advance_ready()

    @property
    def published_sample_ns(self) -> int | None:
        """The instant of the newest sample published (None before the first)."""
        return self._sample_ns if self._published_k >= 0 else None

    # -- inputs -------------------------------------------------------------------------
    def _on_rig_description(self, description, error: str | None) -> None:
        """Another rig on the domain: refuse to start if it started first, else count it (module docstring)."""
        if description is None:
            return
        if description.session_id == self.session_id:
            return
        self.counters["foreign_rigs"] += 1
        mine = (self.description.session_started_unix_ns, self.session_id)
        theirs = (description.session_started_unix_ns, description.session_id)
        if self.state == "starting" and theirs < mine:
            self.fatal_error = ConfigError(
                f"another rig is on this ROS domain ({description.source}, session {description.session_id}); "
                "its traffic would mix with this one's: run this graph on another ROS_DOMAIN_ID")
            self.state = "refused"
            return
        self.get_logger().error(f"another rig is on this ROS domain ({description.source}, session "
                                f"{description.session_id}): ignoring its traffic (counted)")

    def _on_segment(self, msg: String) -> None:
        try:
            segment = decode(msg.data)
        except ConfigError as err:
            self.counters["bad_segments"] += 1
            self.get_logger().error(f"rejected excitation segment: {err}", throttle_duration_sec=5.0)
            return
        if segment.session_id != self.session_id:
            self.counters["foreign_segments"] += 1
            self.get_logger().warn(f"ignored excitation segment {segment.index} of session {segment.session_id!r}",
                                   throttle_duration_sec=5.0)
            return
        try:
            self.rig.push_segment(segment)
        except ConfigError as err:
            self.counters["bad_segments"] += 1
            self.get_logger().error(f"rejected excitation segment: {err}", throttle_duration_sec=5.0)
            return
        if self.state == "running" and self.settings.mode == "lockstep":
            self._advance_ready()

    def _on_command(self, tail: str, data: bytes) -> None:
        try:
            stamp, frame_id, _, voltage = decode_stamped_joint_state(data)
        except CdrError:
            self.counters["bad_commands"] += 1  # (not a JointState of the rig's layout)
            return
        if frame_session(frame_id) != self.session_id:
            self.counters["foreign_commands"] += 1
            return
        if voltage is None or not math.isfinite(voltage):
            self.counters["bad_commands"] += 1
            return
        if stamp % self.rig.period_ns:
            self._on_watchdog_command(tail, voltage)
            return
        self._last_answered_ns[tail] = max(self._last_answered_ns[tail], stamp)
        applied = self._applied_answer.get(tail)
        if applied is not None and applied[0] == stamp and applied[1] != voltage:
            self.counters["conflicting_commands"] += 1
            self._invalidate(f"two different commands answered the {tail} tail's sample at {stamp * 1e-9:.4f} s "
                             f"(another publisher on {command_topic(tail)}?)")
            return
        if self.settings.mode == "realtime":
            self._command_silence[tail].restart()
            self._rt_account.answered(tail, stamp // self.rig.period_ns, time.monotonic_ns())
            if stamp == self.rig.t_ns:
                self._answer[tail] = voltage
                self._present[tail] = True
            else:
                self.counters["stale_commands"] += 1
            return
        if not self._present[tail] and tail in self.settings.awaited_tails:
            self._present[tail] = True
            self.get_logger().info(f"{tail} controller answers again; waiting for it from now on")
        if self._published_k == self.rig.k and stamp == self.rig.t_ns:
            if tail in self._answer:
                if self._answer[tail] != voltage:
                    self.counters["conflicting_commands"] += 1
                    self._invalidate(f"two different commands answered the {tail} tail's sample at "
                                     f"{stamp * 1e-9:.4f} s (another publisher on {command_topic(tail)}?)")
                return
            self._answer[tail] = voltage
            self._advance_ready()
        else:
            self.counters["stale_commands"] += 1

    def _on_watchdog_command(self, tail: str, voltage: float) -> None:
        """A command between samples: the tail's controller lost its strain and ramps to 0 V on its own."""
        self.counters[f"watchdog_commands_{tail}"] += 1
        if self.settings.mode == "realtime":
            self._target[TAILS.index(tail)] = voltage  # (as a rig bridge does: it drives the ramp)
            return
        self._invalidate(f"the {tail} controller's watchdog fired (its strain stalled beyond its watchdog time)")

    def _invalidate(self, reason: str) -> None:
        """Lockstep only: a wall-clock fallback fired, the samples from here on are not the deterministic ones."""
        if (self.settings.mode != "lockstep" or self.invalid_reason is not None
                or self.state not in ("starting", "running")):
            return
        self.invalid_reason = f"{reason} at rig time {self.rig.t_s:.4f} s"
        self.get_logger().error(f"this lockstep run is INVALID from here on: {self.invalid_reason}")
        self._publish_diagnostics()

    # -- lockstep -----------------------------------------------------------------------
    def _publish_sample(self) -> None:
        sample = self.rig.measure()
        t_ns = sample.t_ns
        strain, force = sample.strain_ue, sample.excitation_force_ue_per_s2
        self._sample_bytes = (
            self._strain_encoder[0].encode(t_ns, strain[0], force[0]),
            self._strain_encoder[1].encode(t_ns, strain[1], force[1]),
            self._accel_encoder.encode(t_ns, sample.base_accel_g * STANDARD_GRAVITY_M_S2),
        )
        self._sample_ns = t_ns
        self._send_sample(t_ns, clock=sample.k % self.settings.clock_period_samples == 0)
        self._published_k = sample.k
        self._answer = {}
        self._wait.restart()

    def _send_sample(self, t_ns: int, clock: bool) -> None:
        """Publish the current sample's bytes (stamped ``t_ns``), with /clock when asked."""
        try:
            if clock:
                self._clock_pub.publish(encode_clock(t_ns))
            right, left, accel = self._sample_bytes
            self._strain_pub[TAILS[0]].publish(right)
            self._strain_pub[TAILS[1]].publish(left)
            self._accel_pub.publish(accel)
        except Exception:
            if self.context.ok():
                raise
            self.state = "stopped"  # a signal shut the context down between two publishes: the requested stop
            return
        self._last_send = self._wall()

    def _awaited_now(self) -> list[str]:
        return [t for t in self.settings.awaited_tails if self._present[t] and t not in self._answer]

    def _advance_ready(self) -> None:
        """Advance as far as answers and segments allow (called from callbacks, never blocks).

        With nobody to wait for, the plant runs free in bursts of at most
        5 ms and then yields to the executor, so other callbacks, timers and
        Ctrl-C are served.
        """
        burst_end = None
        while self.state == "running" and self.settings.mode == "lockstep":
            if self._published_k < self.rig.k:
                # Sample k is not out yet: it needs a segment first (and the pacing subscribers to catch up).
                if self.rig.needs_segment() or self._paced_out():
                    return
                self._publish_sample()
            if self._awaited_now():
                return
            self._step()
            if self.state != "running":
                return
            if self.rig.needs_segment():
                # Tell the generator where we are, then wait for its segment.
                self._clock_pub.publish(encode_clock(self.rig.t_ns))
                self._wait.restart()
                return
            if self._paced_out():
                return
            self._publish_sample()
            if self._awaited_now():
                return
            now = self._wall()
            burst_end = burst_end or now + 0.005
            if now > burst_end:
                if self.context.ok():  # (checked once a burst, not per sample: it takes a lock)
                    self._yield_timer.reset()
                return

    def _resume(self) -> None:
        self._yield_timer.cancel()
        self._advance_ready()

    def _step(self) -> None:
        for i, t in enumerate(TAILS):
            if t in self._answer:
                self._target[i] = self._answer[t]
                self._applied_answer[t] = (self.rig.t_ns, self._answer[t])
            elif t in self.settings.awaited_tails and not self._present[t]:
                self._target[i] = 0.0  # a silent controller's tail ramps to 0 V (never holds its last command)
        applied = (self.limiter.apply(0, self._target[0]), self.limiter.apply(1, self._target[1]))
        try:
            self.rig.advance(applied)
        except EscapeFault as fault:
            self._finish(fault)
            return
        if self._n_samples is not None and self.rig.k >= self._n_samples:
            self._finish(None)

    def _finish(self, fault: EscapeFault | None) -> None:
        self.fault = fault
        self.state = "faulted" if fault else "done"
        self.done = True
        self._finished_wall = self._wall()
        wall = self._finished_wall - self._started_wall
        if fault:
            self.get_logger().error(str(fault))
        else:
            self.get_logger().info(
                f"run complete: {self.rig.k} samples, {self.rig.t_s:.3f} s of rig time in {wall:.3f} s wall "
                f"({self.rig.k / wall:.0f} steps/s, real-time factor {self.rig.t_s / wall:.2f})")
        if self.invalid_reason is not None:
            self.get_logger().error(f"the lockstep run is INVALID: {self.invalid_reason}")
        self._publish_diagnostics()

    def _watchdog(self) -> None:
        now = self._wall()
        if self.state == "starting":
            if self._ready() or now >= self._startup_deadline:
                self._start()
            return
        if self.state != "running":
            return
        if self.settings.mode == "realtime":
            self._realtime_supervision(now)
            return
        waited = self._wait.elapsed(now)
        if self._published_k < self.rig.k and self._paced_out():
            self._check_pacing()
            return
        if self._published_k < self.rig.k:  # waiting for a segment
            if waited >= self.settings.command_timeout_s:
                self.counters["excitation_timeouts"] += 1
                self.get_logger().warn(
                    f"no excitation segment for t = {self.rig.t_s:.4f} s after {waited:.2f} s: holding the last one")
                self._invalidate("the excitation segment did not arrive in time (the last one was held)")
                self.rig.hold_excitation()
                self._advance_ready()
            return
        missing = self._awaited_now()
        if not missing:
            return
        timed_out = [t for t in missing if waited >= self._answer_timeout_s(t)]
        if timed_out:
            for t in timed_out:
                limit_s = self._answer_timeout_s(t)
                self.counters[f"command_timeouts_{t}"] += 1
                self._present[t] = False
                self.get_logger().warn(
                    f"{t} controller did not answer sample {self._published_k} within "
                    f"{limit_s:g} s: ramping its tail to 0 V, not waiting for it")
                self._invalidate(f"the {t} controller did not answer within {limit_s:g} s")
            self._advance_ready()
        elif now - self._last_send >= self.settings.resend_period_s:
            self.counters["resends"] += 1
            self._send_sample(self._sample_ns, clock=False)

    def _answer_timeout_s(self, tail: str) -> float:
        """How long a lockstep sample waits for ``tail``'s answer: its first answer belongs to the start-up.

        A controller answers its first sample only once the middleware has matched the plant's strain
        writer to its reader from both sides, which on a loaded machine can take longer than one
        ``command_timeout_s``; until a tail has answered once it gets ``startup_timeout_s`` (the wait
        for controllers at start), after that ``command_timeout_s``.
        """
        if self._last_answered_ns[tail] < 0:
            return max(self.settings.command_timeout_s, self.settings.startup_timeout_s)
        return self.settings.command_timeout_s

    # -- real time ----------------------------------------------------------------------
    def _realtime_supervision(self, now: float) -> None:
        """A tail whose controller sent nothing for ``command_timeout_s`` is driven to 0 V (ramped)."""
        for t in self.settings.awaited_tails:
            if self._present[t] and self._command_silence[t].elapsed(now) >= self.settings.command_timeout_s:
                self._present[t] = False
                self.counters[f"command_timeouts_{t}"] += 1
                self.get_logger().warn(f"no command from the {t} controller for {self.settings.command_timeout_s:g} s: "
                                       "ramping its tail to 0 V")

    def _realtime_tick(self) -> None:
        """Serve every sample whose instant has come (more than one after a stall), each on its own deadline."""
        if self.state != "running":
            self._rt_timer.cancel()
            return
        due = self._rt_clock.last_due()
        if due <= self.rig.k:
            # The timer fired a little before the next sample instant (timer and clock phases differ by
            # microseconds, timer jitter): serve that sample now, early by less than a quarter period,
            # rather than a whole period late at the next tick. (Never sleep here: that would hold up
            # the command callbacks of this same executor.)
            if self._rt_clock.seconds_until(self.rig.k + 1) > 0.25 * self.rig.period_ns * 1e-9:
                return
            due = self.rig.k + 1
        while self.rig.k < due:
            # The interval of the sample that is out is integrated now, with the commands that answered it.
            self.counters["late_commands"] += len(self._rt_account.close(self.rig.k))
            self._step()
            if self.state != "running":
                return
            if self.rig.needs_segment():
                self.counters["excitation_timeouts"] += 1
                self.rig.hold_excitation()
            self._publish_sample()
            self._rt_account.published(self.rig.k, time.monotonic_ns(), self._rt_clock.due_ns(self.rig.k))

    def _configure_realtime(self) -> None:
        """SCHED_FIFO and locked memory as the settings ask; one log line per request, a warning where refused."""
        report = configure_realtime(self.settings.realtime_priority, self.settings.lock_memory, what="plant_simulator")
        for level, line in report.lines:
            (self.get_logger().info if level == "info" else self.get_logger().warn)(line)

    # -- pacing -------------------------------------------------------------------------
    def _on_ack(self, data: bytes) -> None:
        try:
            stamp, who = decode_header(data)
        except CdrError:
            return
        self._acked[who] = max(self._acked.get(who, -1), stamp // self.rig.period_ns)
        if self.state == "running" and self.settings.mode == "lockstep" and self._published_k < self.rig.k:
            self._advance_ready()

    def _paced_out(self) -> bool:
        """True while publishing sample k would run more than the window ahead of a pacing subscriber."""
        if not self._pacing:
            return False
        slowest = min(self._acked.values()) if len(self._acked) >= self._pacing else -1
        return self.rig.k - slowest > self.settings.pacing_window_samples

    def _check_pacing(self) -> None:
        """Stop waiting for pacing subscribers that have left the graph (watchdog, while paced out)."""
        present = self._ack_sub.get_publisher_count()
        if present < self._pacing:
            self.counters["pacing_lost"] += self._pacing - present
            self.get_logger().error(
                f"{self._pacing - present} of {self._pacing} pacing subscriber(s) left the graph at sample "
                f"{self.rig.k}: no longer waiting for them (their record of the run is incomplete)")
            self._pacing = present
            self._acked = dict(sorted(self._acked.items(), key=lambda kv: -kv[1])[:present])
            self._advance_ready()

    # -- reporting ----------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        now = self._wall()
        mark_t, mark_k = self._rate_mark
        if now > mark_t:
            self._steps_per_s = (self.rig.k - mark_k) / (now - mark_t)
        self._rate_mark = (now, self.rig.k)
        rtf = self._steps_per_s / self.rig_config.sample_rate_hz
        timeouts = self.counters["command_timeouts_right"] + self.counters["command_timeouts_left"]
        rejected = ("bad_segments", "bad_commands", "foreign_commands", "foreign_segments", "foreign_rigs",
                    "conflicting_commands")
        limited = self.limiter.counts(TAILS)
        if self.fault is not None:
            level, message = DiagnosticStatus.ERROR, str(self.fault)
        elif self.invalid_reason is not None:
            level, message = DiagnosticStatus.ERROR, f"lockstep run invalid: {self.invalid_reason}"
        elif (timeouts or self.counters["excitation_timeouts"] or any(self.counters[k] for k in rejected)
              or any(limited.values())):
            level, message = DiagnosticStatus.WARN, "inputs timed out, were rejected or limited; see counters"
        else:
            level, message = DiagnosticStatus.OK, self.state
        run_wall = (now if not self.done else self._finished_wall) - self._started_wall
        values = {
            "state": self.state,
            "mode": self.settings.mode,
            "sample": self.rig.k,
            "run_wall_s": f"{run_wall:.6f}" if self._started_wall else "0",
            "rig_time_s": f"{self.rig.t_s:.6f}",
            "steps_per_s": f"{self._steps_per_s:.1f}",
            "real_time_factor": f"{rtf:.3f}",
            "clipped_samples": self.rig.clipped_samples,
            "controllers_present": ",".join(t for t in TAILS if self._present[t]) or "none",
            "session_id": self.session_id,
            "lockstep_valid": "-" if self.settings.mode != "lockstep" else str(self.invalid_reason is None).lower(),
            "invalid_reason": self.invalid_reason or "",
            "applied_voltage_right_v": self.limiter.voltage_v[0],
            "applied_voltage_left_v": self.limiter.voltage_v[1],
            "limited_base_accel_segments": self.rig.limited_segments,
            "stalls": self._wait.stalls,
            "longest_stall_s": f"{self._wait.longest_stall_s:.3f}",
            **limited,
            **self.counters,
        }
        if self.settings.mode == "realtime":
            values.update(self._rt_account.summary())
        status = DiagnosticStatus(
            level=level, name=STATUS_NAME, message=message, hardware_id="twin_tail_sim",
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = stamp_from_ns(self.rig.t_ns)
        try:
            self._diag_pub.publish(msg)
        except Exception:
            if self.context.ok():
                raise


def _exit_code(node: PlantSimulatorNode) -> int | None:
    """With shutdown_when_done: 0 when the run completes, 3 when it faulted, 4 when the lockstep run is invalid."""
    if node.done and node.settings.shutdown_when_done:
        return 3 if node.fault else 4 if node.invalid_reason is not None else 0
    return None


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_plant_sim plant_simulator``."""
    raise SystemExit(run_node("plant_simulator", PlantSimulatorNode, args, exit_code=_exit_code))


if __name__ == "__main__":
    main()
