"""The rig bridge's logic, ROS-free: samples in order, commands to the sample they answer, and the safety.

:class:`BridgeCore` sits between the target (datagrams, :mod:`.protocol`) and the graph (the node,
:mod:`.bridge_node`, publishes what it returns and hands it the controllers' commands). Every decision
takes its time from explicit arguments (a wall clock in seconds for supervision, wall nanoseconds for
the latency account), so tests drive it without a clock of their own.

**Time** is the target's sample counter: sample k of the graph is counter + offset, the offset fixed when
the target connects (0 for a fresh target: the first sample is t = 0). At a reconnection after a loss, a
target whose counter went on (a link that was down, a target that stalled) keeps its offset: the samples
it sent meanwhile are a gap, counted and reported like any other -- never relabelled as the samples after
the newest one published. A target whose counter went back (it restarted: protocol v1 has no boot id, a
counter that does not pass the newest sample's is taken for a restart) gets the offset that continues the
graph's time after the newest sample published -- time never runs backwards. Stamps are ``k x period``
(exact integer ns).

**Order**: a sample is published at most once and only if it is newer than every sample published; a
duplicate, or one that arrives after a newer one (reordered), is dropped and counted; a gap is counted as
lost samples (``lost_samples``), and each gap -- samples missing between two published samples -- is one
event (a warning with its range: first missing sample, count) queued in :attr:`BridgeCore.gaps` too, which
the node publishes as one ``/diagnostics`` status per gap (so a bag holds every gap). The published stream
therefore has holes where the network lost samples, never repeats or inversions.

**Commands** are forwarded only for the newest published sample, named by its counter: a controller's
answer to an older sample is late (counted in the latency account, never sent: the target would refuse it
anyway); each tail's value passes the hardware limits of the calibration
(:class:`tail_common.actuator_limits.ActuatorLimiter`, amplitude and slew per sample) exactly once per
sample -- a repeated answer is sent again unchanged.

**Safety**, independent of the controllers:

* outputs are 0 V until :meth:`BridgeCore.arm`; the bridge then forwards the controllers' commands;
  while disarmed every sample is answered with 0 V and the ARMED bit clear;
* :meth:`BridgeCore.estop` (and a disarm request) ramps both tails to 0 V at the hardware slew limit,
  then disarms; re-arming is explicit;
* a tail whose controller has not answered for ``watchdog_samples`` samples is driven to 0 V by the
  bridge (ramped by the same limiter) until its controller answers again;
* no sample from the target for ``target_timeout_s`` (measured by a
  :class:`tail_common.supervision.SilenceTimer`: a stall of the bridge itself is not the target's silence)
  disarms, reports an error, and needs an explicit re-arm once the target is back;
* the run ends after ``duration_s`` of rig time (0: never): no sample past it is published, the outputs
  ramp to 0 V at the slew limit and disarm, ``state`` on ``/diagnostics`` turns ``done`` (what the plant
  simulator does at its ``duration_s``); the target keeps sampling, answered with 0 V;
* every such event is queued in :attr:`BridgeCore.events` (level, one line) for the log and ``/diagnostics``.

**Real time**: :class:`tail_common.realtime.LoopAccount` per awaited tail: a sample is "published" when
its datagram came off the wire, "answered" when the tail's controller's command went on the wire; a
sample's deadline is the arrival of the next one (the target needs the command before it sends it). The
account is of the controllers' commands, so it counts the samples taken while armed and not e-stopping
(``rt_samples``): disarmed, the bridge itself answers 0 V at once, which says nothing of the loop; a tail
its watchdog drives is late (its controller did not answer). The target's own
verdict (the LATE_COMMAND status bit) is counted too (``target_late_samples``).
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Callable

from tail_common.actuator_limits import ActuatorLimiter
from tail_common.config import param, validate
from tail_common.parameters import TAILS
from tail_common.realtime import LoopAccount
from tail_common.segments import decode as decode_segment
from tail_common.segments import encode as encode_segment_json
from tail_common.segments import shifted
from tail_common.supervision import SilenceTimer

from . import protocol
from .calibration import RigCalibration

__all__ = ["BridgeSettings", "BridgeSample", "BridgeCore", "WAIT_CHOICES"]

WAIT_CHOICES = ("both", "right", "left", "none")


@dataclasses.dataclass(frozen=True)
class BridgeSettings:
    """How the bridge talks to the target and supervises it."""

    target_host: str = param("127.0.0.1", description="the target's address")
    target_port: int = param(25000, description="the target's UDP port", ge=1, le=65535)
    local_port: int = param(0, description="the bridge's own UDP port; 0 = any free one", ge=0, le=65535)
    target_timeout_s: float = param(0.5, description="no sample for this long: the target is lost (disarm)",
                                    unit="s", gt=0.0)
    watchdog_samples: int = param(200, description="a tail whose controller has not answered for this many "
                                  "samples is driven to 0 V", ge=1)
    hello_period_s: float = param(0.2, description="while not connected, say HELLO this often", unit="s", gt=0.0)
    segment_repeats: int = param(3, description="send every excitation segment this many times (UDP loss)",
                                 ge=1, le=10)
    wait_for_controllers: str = param("both", description="tails whose commands the real-time account expects",
                                      choices=WAIT_CHOICES)
    duration_s: float = param(0.0, description="end the run after this much rig time (samples x period): ramp to "
                              "0 V, disarm, publish no further sample; 0 = run until stopped", unit="s", ge=0.0)
    hello_after_segments: int = param(0, description="say HELLO (start the target's run) only once this many "
                                      "excitation segments are held, so that the program starts at sample 0; 0 = at "
                                      "once", ge=0)
    min_strain_subscribers: int = param(0, description="say HELLO (start the target's run) only once each strain "
                                        "topic has this many subscribers (the recorder, the controllers), so that a "
                                        "bag starts at sample 0; the plant simulator's min_strain_subscribers", ge=0)
    startup_timeout_s: float = param(10.0, description="wall time the first HELLO waits for the graph (subscribers, "
                                     "controllers); then the run starts anyway, with a warning naming what is "
                                     "missing (the plant simulator's startup_timeout_s)", unit="s", ge=0.0)
    receive_buffer_bytes: int = param(4 * 1024 * 1024, description="UDP receive buffer asked of the OS "
                                      "(SO_RCVBUF; capped by net.core.rmem_max): samples it holds while the receiver "
                                      "is stalled are late, not lost; 0 = the OS default", unit="bytes", ge=0)
    realtime_priority: int = param(50, description="SCHED_FIFO priority of the bridge's threads (the receiver "
                                   "among them); 0 = the default scheduler", ge=0, le=99)
    lock_memory: bool = param(True, description="lock the bridge's memory (mlockall)")

    def __post_init__(self) -> None:
        validate(self)

    @property
    def awaited_tails(self) -> tuple[str, ...]:
        """Tails whose controller answers are expected every sample."""
        return {"both": TAILS, "none": ()}.get(self.wait_for_controllers, (self.wait_for_controllers,))


@dataclasses.dataclass(frozen=True)
class BridgeSample:
    """A sample to publish, in engineering units: strain (ue), force (ue/s^2), base acceleration (m/s^2)."""

    k: int
    t_ns: int
    strain_ue: tuple[float, float]
    excitation_force_ue_per_s2: tuple[float, float]
    base_accel_m_s2: float
    status: int


class BridgeCore:
    """The bridge between target datagrams and the graph (module docstring)."""

    def __init__(self, calibration: RigCalibration, settings: BridgeSettings, session_id: str,
                 send: Callable[[bytes], None], clock: Callable[[], float]):
        self.calibration = calibration
        self.settings = settings
        self.session_id = session_id
        self.session = protocol.session_hash(session_id)
        self.period_ns = calibration.sample_period_ns
        self._send = send
        self._clock = clock
        self.limiter = ActuatorLimiter(calibration.max_pzt_voltage_v, calibration.max_pzt_slew_v_per_s,
                                       self.period_ns * 1e-9, len(TAILS))
        self.account = LoopAccount(settings.awaited_tails, self.period_ns)
        self.silence = SilenceTimer(clock=clock)
        self.events: collections.deque[tuple[str, str]] = collections.deque(maxlen=1000)
        self.connected = False
        self.offset: int | None = None
        self._offset_before_loss: int | None = None  # (the lost target's offset: kept if its counter went on)
        self.last_k = -1  # newest sample published
        self.armed = False
        self.estopping = False
        self.error: str | None = None
        self._answered_k = [-1 << 62, -1 << 62]  # newest sample each tail's controller answered
        self._sent: dict[int, tuple[int, bytes]] = {}  # tail index -> (k, datagram) of its newest command
        self._watchdog = [False, False]
        self._segments: list = []
        self._last_hello = -1e300
        self._waiting_since: float | None = None  # (wall s of the first poll: the start-up wait's origin)
        self._started = False  # (the first HELLO was said: the graph's start-up wait is over)
        self.last_gap: tuple[int, int] | None = None
        self.gaps: collections.deque[tuple[int, int]] = collections.deque(maxlen=1000)  # (first missing, count)
        self.done = False  # the run reached duration_s
        self.end_k = (round(settings.duration_s * 1e9 / self.period_ns) if settings.duration_s > 0 else None)
        self.counters = collections.Counter({
            "samples": 0, "lost_samples": 0, "duplicate_samples": 0, "reordered_samples": 0,
            "gaps": 0, "target_late_samples": 0, "target_overrange_samples": 0, "target_clipped_samples": 0,
            "late_answers": 0, "future_commands": 0, "repeated_commands": 0, "commands_while_disarmed": 0,
            "commands_sent": 0, "watchdog_right": 0, "watchdog_left": 0, "target_losses": 0, "estops": 0,
            "arms": 0, "hellos": 0, "segments_sent": 0, "oversize_segments": 0,
            **{f"refused_{r}": 0 for r in protocol.REASONS}, "refused_kind_from_target": 0,
        })

    def _event(self, level: str, text: str) -> None:
        self.events.append((level, text))

    # -- the target ---------------------------------------------------------------------------
    def poll(self, graph_missing: str = "") -> None:
        """Periodic supervision (the node's timer, every few tens of ms): HELLO, target loss.

        ``graph_missing`` names what the graph still lacks before the run may start (the node counts the
        strain topics' subscribers and the awaited controllers); empty when it is complete. The first
        HELLO -- the target's sample 0 -- waits for it and for the program's segments
        (``hello_after_segments``) at most ``startup_timeout_s``, then the run starts with a warning
        naming what is missing. A reconnection after a loss never waits: the run is under way.
        """
        now = self._clock()
        if not self.connected:
            if not self._started and not self._may_start(now, graph_missing):
                return
            if now - self._last_hello >= self.settings.hello_period_s:
                self._last_hello = now
                self._send(protocol.encode_hello(self.session))
                self.counters["hellos"] += 1
            return
        silent = self.silence.elapsed(now)
        if silent >= self.settings.target_timeout_s:
            self.connected = False
            self._offset_before_loss, self.offset = self.offset, None
            self.counters["target_losses"] += 1
            was_armed = self.armed
            self._disarm()
            self.error = (f"target lost: no sample for {silent:.3f} s (target_timeout_s = "
                          f"{self.settings.target_timeout_s:g}) after sample {self.last_k}"
                          + ("; outputs disarmed, re-arm once it is back" if was_armed else ""))
            self._event("error", self.error)

    def _may_start(self, now: float, graph_missing: str) -> bool:
        """Whether the first HELLO may go now (:meth:`poll`); the warning once the wait timed out."""
        if self._waiting_since is None:
            self._waiting_since = now
        held, wanted = len(self._segments), self.settings.hello_after_segments
        missing = [m for m in (graph_missing, f"{wanted - held} excitation segment(s)" if held < wanted else "") if m]
        if missing and now - self._waiting_since < self.settings.startup_timeout_s:
            return False
        self._started = True
        if missing:
            self._event("warn", f"starting the run without {' and '.join(missing)} after "
                        f"{self.settings.startup_timeout_s:g} s (startup_timeout_s)")
        return True

    def on_datagram(self, data: bytes, wall_ns: int) -> BridgeSample | None:
        """A datagram from the target: the sample to publish, or None (refused, old, repeated)."""
        try:
            d = protocol.decode(data, self.session)
        except protocol.ProtocolError as err:
            self.counters[f"refused_{err.reason}"] += 1
            if self.counters[f"refused_{err.reason}"] == 1:
                self._event("warn", f"refused a datagram from the target: {err}")
            return None
        if d.kind != protocol.SAMPLE:
            self.counters["refused_kind_from_target"] += 1
            return None
        if not self.connected:
            before = self._offset_before_loss
            went_on = before is not None and d.counter + before > self.last_k
            self.offset = before if went_on else self.last_k + 1 - d.counter
            self.connected = True
            self.silence.restart()
            self._event("info", f"target connected at its sample {d.counter} (graph sample {d.counter + self.offset}"
                        + (", its counter went on: what it sent meanwhile is lost" if went_on else "") + ")"
                        + ("; outputs stay disarmed until re-armed" if self.error else ""))
            for segment in self._segments:
                self._forward(segment)
        k = d.counter + self.offset
        if self.end_k is not None and k >= self.end_k:
            self.silence.restart()  # (the target is alive: after the run, not lost)
            self._end_of_run(k, wall_ns)
            return None
        if k <= self.last_k:
            self.counters["duplicate_samples" if k == self.last_k else "reordered_samples"] += 1
            return None
        self.silence.restart()
        if k > self.last_k + 1 and self.last_k >= 0:
            self._gap(self.last_k + 1, k - self.last_k - 1)
        if self.last_k >= 0:
            self.account.close(self.last_k)
        self.last_k = k
        self.counters["samples"] += 1
        for bit, name in ((protocol.LATE_COMMAND, "target_late_samples"),
                          (protocol.OVERRANGE, "target_overrange_samples"),
                          (protocol.OUTPUT_CLIPPED, "target_clipped_samples")):
            if d.status & bit:
                self.counters[name] += 1
        if self.armed and not self.estopping:  # (the account is of the controllers' commands: module docstring)
            self.account.published(k, wall_ns)
        self._supervise(k, wall_ns)
        cal = self.calibration
        v = d.values
        return BridgeSample(k, k * self.period_ns, (cal.strain_ue(v[0]), cal.strain_ue(v[1])),
                            (cal.force_ue_per_s2(v[3]), cal.force_ue_per_s2(v[4])), cal.base_accel_m_s2(v[2]),
                            d.status)

    def _gap(self, first: int, count: int) -> None:
        """Samples ``first`` .. ``first + count - 1`` never came: counted, one event, one entry of :attr:`gaps`."""
        self.counters["lost_samples"] += count
        self.counters["gaps"] += 1
        self.last_gap = (first, first + count - 1)
        self.gaps.append((first, count))
        self._event("warn", f"lost {count} sample(s) from sample {first} (gap {first}-{first + count - 1})")

    def _end_of_run(self, k: int, wall_ns: int) -> None:
        """A sample past ``duration_s``: not published; the outputs ramp to 0 V and disarm (as an e-stop)."""
        if not self.done:
            self.done = True
            if self.last_k >= 0:
                self.account.close(self.last_k)
            self._event("info", f"end of the run at sample {self.end_k} (duration_s = {self.settings.duration_s:g}): "
                        "ramping to 0 V and disarming; no further sample is published")
            self.estop("end of the run")
        if self.armed:  # (the ramp: the bridge's own answers, at the target's counter)
            values = [self.limiter.apply(i, 0.0) for i in range(len(TAILS))]
            self._send_command(k, (0, 1), tuple(values), armed=True, wall_ns=wall_ns)
            if self.limiter.voltage_v == [0.0, 0.0]:
                self._disarm()
                self._event("info", f"outputs at 0 V and disarmed at target sample {k - self.offset}")
        else:
            self._send_command(k, (0, 1), (0.0, 0.0), armed=False, wall_ns=wall_ns)

    # -- safety at each sample ----------------------------------------------------------------
    def _supervise(self, k: int, wall_ns: int) -> None:
        """The bridge's own answers for sample ``k``: disarmed, e-stop ramp, watchdog."""
        if not self.armed:
            self._send_command(k, (0, 1), (0.0, 0.0), armed=False, wall_ns=wall_ns)
            return
        own = []
        for i, tail in enumerate(TAILS):
            if self.estopping:
                own.append(i)
            elif k - self._answered_k[i] > self.settings.watchdog_samples:
                if not self._watchdog[i]:
                    self._watchdog[i] = True
                    self.counters[f"watchdog_{tail}"] += 1
                    self._event("warn", f"no command from the {tail} controller for {self.settings.watchdog_samples} "
                                f"samples: ramping its tail to 0 V")
                own.append(i)
        if own:
            values = [0.0, 0.0]
            for i in own:
                values[i] = self.limiter.apply(i, 0.0)
            self._send_command(k, tuple(own), tuple(values), armed=True, wall_ns=wall_ns)
        if self.estopping and self.limiter.voltage_v == [0.0, 0.0]:
            self.estopping = False
            self._disarm()
            self._event("warn", f"e-stop complete at sample {k}: outputs at 0 V, disarmed; re-arm to continue")

    def _send_command(self, k: int, tails: tuple[int, ...], pzt_v: tuple[float, float], armed: bool,
                      wall_ns: int, account: bool = False) -> None:
        """Send sample ``k``'s command; ``account``: it is a controller's answer (the latency account's)."""
        status = protocol.ARMED if armed else 0
        for i in tails:
            status |= protocol.VALID_BITS[i]
        data = protocol.encode_command(self.session, k - self.offset, status,
                                       tuple(self.calibration.dac_v(v) for v in pzt_v))
        self._send(data)
        self.counters["commands_sent"] += 1
        for i in tails:
            self._sent[i] = (k, data)
            if account and TAILS[i] in self.account.channels:
                self.account.answered(TAILS[i], k, wall_ns)

    def on_command(self, tail: str, stamp_ns: int, voltage_v: float, wall_ns: int) -> None:
        """A controller's command for the sample stamped ``stamp_ns`` (the node decoded it)."""
        if self.done:
            return  # (the run has ended: the bridge ramps the outputs itself)
        i = TAILS.index(tail)
        k, rest = divmod(stamp_ns, self.period_ns)
        if rest or k > self.last_k:
            self.counters["future_commands"] += 1
            return
        if k < self.last_k:
            self.counters["late_answers"] += 1
            self.account.answered(tail, k, wall_ns)  # (counted in the histogram's tail, never sent)
            return
        self._answered_k[i] = k
        if self._watchdog[i]:
            self._watchdog[i] = False
            self._event("info", f"the {tail} controller answers again at sample {k}")
        if not self.armed:
            self.counters["commands_while_disarmed"] += 1
            return
        sent = self._sent.get(i)
        if sent is not None and sent[0] == k:
            self.counters["repeated_commands"] += 1
            return
        if self.estopping or not self.connected:
            return
        values = [0.0, 0.0]
        values[i] = self.limiter.apply(i, voltage_v)
        self._send_command(k, (i,), tuple(values), armed=True, wall_ns=wall_ns, account=True)

    # -- the operator ---------------------------------------------------------------------------
    def arm(self) -> tuple[bool, str]:
        """Enable the outputs; refused (False, why) without a target, during an e-stop ramp or after the run."""
        if self.done:
            return False, "the run has ended (duration_s): start a new run to arm again"
        if not self.connected:
            return False, "no target connected: cannot arm (is the target running and reachable?)"
        if self.estopping:
            return False, "an e-stop is ramping the outputs to 0 V: arm again once it has completed"
        if self.armed:
            return True, "already armed"
        self.armed = True
        self.error = None
        self.counters["arms"] += 1
        self._event("info", f"armed at sample {self.last_k}")
        return True, "armed"

    def estop(self, why: str) -> tuple[bool, str]:
        """Ramp both tails to 0 V at the hardware slew limit, then disarm."""
        if not self.armed:
            return True, "not armed: outputs are at 0 V"
        if not self.estopping:
            self.estopping = True
            self.counters["estops"] += 1
            self._event("warn", f"e-stop ({why}) at sample {self.last_k}: ramping both tails to 0 V")
        return True, "ramping to 0 V, then disarming"

    def _disarm(self) -> None:
        self.armed = False
        self.estopping = False
        # A disarmed target drives 0 V (protocol): the limiter starts from there when re-armed.
        self.limiter.voltage_v = [0.0, 0.0]

    # -- excitation -----------------------------------------------------------------------------
    def forward_segment(self, text: str) -> None:
        """An excitation segment (JSON) for the target: kept (a reconnecting target gets it again) and sent."""
        segment = decode_segment(text)
        self._segments.append(segment)
        if self.connected:
            self._forward(segment)

    def _forward(self, segment) -> None:
        # The target counts in its own samples: graph time t = (counter + offset) x period.
        local = shifted(segment, -self.offset * self.period_ns) if self.offset else segment
        try:
            data = protocol.encode_segment(self.session, segment.index, encode_segment_json(local))
        except ValueError as err:
            self.counters["oversize_segments"] += 1
            self._event("error", str(err))
            return
        for _ in range(self.settings.segment_repeats):
            self._send(data)
        self.counters["segments_sent"] += 1

    # -- reporting ------------------------------------------------------------------------------
    def summary(self) -> dict:
        """State, counters, limiter counts and the real-time account, as plain values for /diagnostics."""
        return {
            "connected": str(self.connected).lower(),
            "armed": str(self.armed).lower(),
            "estopping": str(self.estopping).lower(),
            "state": "done" if self.done else "running" if self.connected else "waiting",
            "error": self.error or "",
            "sample": self.last_k,
            "last_gap": "" if self.last_gap is None else f"{self.last_gap[0]}-{self.last_gap[1]}",
            "applied_voltage_right_v": self.limiter.voltage_v[0],
            "applied_voltage_left_v": self.limiter.voltage_v[1],
            "session_id": self.session_id,
            "calibration": self.calibration.to_json(),
            **self.limiter.counts(TAILS),
            **dict(self.counters),
            **self.account.summary(),
        }
