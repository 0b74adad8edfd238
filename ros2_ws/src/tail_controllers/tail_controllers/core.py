"""One tail's controller, ROS-free: the exact per-sample computation the node and the offline simulation share.

:class:`TailControllerCore` answers each strain sample of its tail with a
PZT voltage::

    core.push_segment(segment)        # every excitation segment, in order (program events, frequency)
    core.step(t_ns, strain_ue) -> V   # once per sample, in stamp order

At each sample, in this order:

1. the tail's ``controller`` events due (event time <= t_k) are applied:
   ``enabled`` and parameter changes, validated like a parameter set;
2. the sample is checked (:class:`~tail_controllers.safety.ActuatorSafety`);
   an invalid one is replaced by the last valid strain for the estimators
   and filters (so time keeps running and no NaN enters a state) and its
   target command is 0 V;
3. the velocity estimate (:mod:`~tail_controllers.velocity_estimation`,
   given the command applied since the previous sample), the tracked
   response frequency (:class:`~tail_controllers.frequency_tracking.ZeroCrossingTracker`)
   and the excitation's response frequency (from the segment covering t_k)
   are updated;
4. the law computes its voltage; during a law change the outgoing law keeps
   running and the output crossfades from it to the new one over
   ``transfer_time_s``; enabling/disabling ramps the output between 0 and the
   law's over the same time while the law keeps running (bumpless transfer:
   nothing restarts, nothing jumps);
5. safety limits (amplitude, slew) give the command; the power meter takes it.

Everything depends only on the samples, segments and settings, never on
wall time, so the node graph in lockstep and
:func:`tail_model.simulation.simulate` give bit-identical commands.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import TYPE_CHECKING, Any, Iterable, Mapping

from tail_common.acquisition import check_sample_rate_hz, sample_period_ns
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters
from tail_common.segments import OPEN_END, Event, Segment

from .frequency_tracking import ZeroCrossingTracker, response_frequency_hz
from .laws import ControlledTail, LawInput, make_law
from .power import PowerMeter
from .safety import ActuatorSafety
from .settings import (
    VELOCITY_METHODS,
    ControllerSettings,
    ControllerSetup,
    default_settings,
    default_setup,
    setup_with_parameters,
    with_parameters,
)
from .velocity_estimation import make_velocity_estimator

if TYPE_CHECKING:
    from tail_common.rig_description import Sampling

__all__ = ["TailControllerCore", "Reconfiguration", "make_controllers"]


@dataclasses.dataclass(frozen=True)
class Reconfiguration:
    """A validated change of a core's settings, built by :meth:`TailControllerCore.prepare`.

    Holds the new settings and the objects the change needs (a new law to
    crossfade to, a new velocity estimator or tracker), all built already:
    applying it (:meth:`TailControllerCore.apply`) cannot fail.
    """

    settings: ControllerSettings
    law: Any = None  # the new law, when the law changes
    estimator: Any = None  # the new velocity estimator, when its settings change
    tracker: Any = None  # the new frequency tracker, when its settings change


class TailControllerCore:
    """See the module docstring."""

    def __init__(self, tail: str, setup: ControllerSetup, settings: ControllerSettings, sampling: Sampling):
        if tail not in TAILS:
            raise ConfigError(f"tail {tail!r} is unknown; accepted: {', '.join(TAILS)}")
        self.tail = tail
        self.setup = setup
        self.settings = settings
        self.sampling = sampling
        self.sample_rate_hz = check_sample_rate_hz(sampling.sample_rate_hz)
        self.period_ns = sample_period_ns(self.sample_rate_hz)
        self.period_s = 1.0 / self.sample_rate_hz
        self.model = ControlledTail(2.0 * math.pi * setup.natural_frequency_hz, setup.actuator_gain_ue_per_s2_v,
                                    setup.safety.voltage_limit_v, tail, self.sample_rate_hz)
        self.safety = ActuatorSafety(setup.safety)
        self.power = PowerMeter(setup.power.capacitance_f, setup.power.window_s, self.period_s)
        self.estimator = make_velocity_estimator(settings.velocity, sampling, setup.actuator_gain_ue_per_s2_v)
        self.tracker = ZeroCrossingTracker(settings.tracker, self.sample_rate_hz)
        self.law = make_law(settings.law, self.model, settings)
        self._outgoing = None  # law being faded out during a law change
        self._fade = 1.0  # weight of the current law in the output
        self._gate = 1.0 if settings.enabled else 0.0  # enable ramp
        self._segments: collections.deque[Segment] = collections.deque()
        self._next_index = 0
        self._events: collections.deque[Event] = collections.deque()
        self._last_t_ns: int | None = None
        self._last_valid_strain: float | None = None
        self.samples = 0
        self.applied_events = 0
        self.rejected_events = 0
        self.irregular_intervals = 0
        self.velocity_ue_per_s = 0.0
        self.law_voltage_v = 0.0
        self.peak_voltage_v = 0.0

    # -- configuration ------------------------------------------------------------------
    def prepare(self, settings: ControllerSettings) -> Reconfiguration:
        """Validate ``settings`` completely and build what they need, changing nothing (:class:`ConfigError`).

        Everything that could refuse the settings runs here: the new law is
        built (a neural weight file is read and checked; for the running law,
        a probe of the same law checks the new gains), and so are a changed
        velocity estimator and tracker (their corners against the Nyquist
        frequency, the observer's bandwidth). Changed values of an estimator
        or a law that is not running are probed too (the other velocity
        method, the neural settings), so that a value the controller could
        never run with is refused when it is set, not when it is used. A node calls this when a
        parameter change is proposed and :meth:`apply` once it is accepted.
        """
        law = make_law(settings.law, self.model, settings)  # (for the running law: a probe, discarded)
        changes_law = settings.law != self.settings.law
        if settings.neural != self.settings.neural and settings.law != "neural":
            make_law("neural", self.model, settings)  # a probe: a weight file the law could never run with
        estimator = None
        if settings.velocity != self.settings.velocity:
            gain = self.setup.actuator_gain_ue_per_s2_v
            estimator = make_velocity_estimator(settings.velocity, self.sampling, gain)
            for method in VELOCITY_METHODS:  # a probe: the other method's values must be usable at this rate too
                if method != settings.velocity.method:
                    make_velocity_estimator(dataclasses.replace(settings.velocity, method=method), self.sampling, gain)
        tracker = (ZeroCrossingTracker(settings.tracker, self.sample_rate_hz)
                   if settings.tracker != self.settings.tracker else None)
        return Reconfiguration(settings, law if changes_law else None, estimator, tracker)

    def apply(self, change: Reconfiguration) -> None:
        """Run with a prepared change from the next sample on, keeping every state that can be kept.

        A new law starts a crossfade from the current one; new gains, damping
        or tuning act at once on the running law; a new velocity estimator or
        tracker takes over settled on the last strain (a short transient).
        """
        if change.law is not None:
            self._outgoing, self.law, self._fade = self.law, change.law, 0.0
        elif change.settings != self.settings:
            self.law.configure(change.settings)
        if change.estimator is not None:
            self.estimator = change.estimator
            self.estimator.reset(self._last_valid_strain or 0.0)
        if change.tracker is not None:
            self.tracker = change.tracker
            self.tracker.reset(self._last_valid_strain or 0.0)
        self.settings = change.settings

    def configure(self, settings: ControllerSettings) -> None:
        """:meth:`prepare` then :meth:`apply`: a refused change raises and leaves everything as it was."""
        if settings != self.settings:
            self.apply(self.prepare(settings))

    def set_parameters(self, changes: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> ControllerSettings:
        """Change flat-named parameters (validated; :class:`ConfigError` on a bad one); returns the new settings."""
        settings = with_parameters(self.settings, changes, self.setup)
        self.configure(settings)
        return settings

    def set_enabled(self, enabled: bool) -> None:
        """Switch the law's output on or off (ramped over ``transfer_time_s``)."""
        self.configure(dataclasses.replace(self.settings, enabled=bool(enabled)))

    # -- excitation segments --------------------------------------------------------------
    def push_segment(self, segment: Segment) -> None:
        """Take the next excitation segment (in order); keeps this tail's controller events.

        Each event's parameters are checked now against the current settings;
        a bad event is dropped and :class:`ConfigError` raised after the
        segment has been taken (the rest of it stays in force).
        """
        if segment.index < self._next_index:
            return
        if segment.index != self._next_index:
            raise ConfigError(f"excitation segment {segment.index} arrived before segment {self._next_index}")
        self._next_index += 1
        self._segments.append(segment)
        errors = []
        for event in segment.events:
            if event.kind != "controller" or event.tail != self.tail:
                continue
            try:
                with_parameters(self.settings, event.parameters, self.setup)
            except ConfigError as err:
                self.rejected_events += 1
                errors.append(f"{self.tail} controller refused the controller event at {event.t_ns * 1e-9:g} s: {err}")
                continue
            self._events.append(event)
        if errors:
            raise ConfigError(errors[0])

    def covers(self, t_ns: int) -> bool:
        """True if a segment received so far covers rig time ``t_ns`` (its events are known)."""
        if not self._segments or self._segments[0].start_ns > t_ns:
            return False
        last = self._segments[-1]
        return last.end_ns == OPEN_END or t_ns < last.end_ns

    def _segment_at(self, t_ns: int) -> Segment | None:
        while len(self._segments) > 1 and self._segments[1].start_ns <= t_ns:
            self._segments.popleft()
        if self._segments and self._segments[0].covers(t_ns):
            return self._segments[0]
        return None

    def _apply(self, event: Event) -> None:
        try:
            settings = with_parameters(self.settings, event.parameters, self.setup)
            if event.enabled is not None:
                settings = dataclasses.replace(settings, enabled=event.enabled)
            self.configure(settings)
        except ConfigError:  # a cross-field check or a law that cannot start (values were checked on receipt)
            self.rejected_events += 1  # (reported on /diagnostics)
            return
        self.applied_events += 1

    # -- the sample -----------------------------------------------------------------------
    def step(self, t_ns: int, strain_ue: float) -> float:
        """The command (V) answering the strain sample stamped ``t_ns``; call once per sample, in order."""
        if self._last_t_ns is None:
            interval_s = self.period_s
        else:
            if t_ns - self._last_t_ns != self.period_ns:
                self.irregular_intervals += 1
            # (a sequence that starts again earlier -- the node re-acquiring after a watchdog trip -- counts one period)
            interval_s = (t_ns - self._last_t_ns) * 1e-9 if t_ns > self._last_t_ns else self.period_s
        while self._events and self._events[0].t_ns <= t_ns:
            self._apply(self._events.popleft())
        valid = self.safety.strain_is_valid(strain_ue)
        if valid:
            u = strain_ue
        else:
            u = self._last_valid_strain if self._last_valid_strain is not None else 0.0
        if self._last_t_ns is None:
            self.estimator.reset(u)
            self.tracker.reset(u)
        self._last_t_ns = t_ns
        self._last_valid_strain = u
        t_s = t_ns * 1e-9
        self.velocity_ue_per_s = self.estimator.update(u, self.safety.voltage_v)
        sample = LawInput(t_s, interval_s, u, self.velocity_ue_per_s,
                          response_frequency_hz(self._segment_at(t_ns)), self.tracker.update(t_s, u))
        out = self.law.step(sample)
        ramp = interval_s / self.settings.transfer_time_s if self.settings.transfer_time_s > 0.0 else 1.0
        if self._outgoing is not None:
            old = self._outgoing.step(sample)
            self._fade = min(1.0, self._fade + ramp)
            out = old + self._fade * (out - old)
            if self._fade >= 1.0:
                self._outgoing = None
        if self.settings.enabled:
            self._gate = min(1.0, self._gate + ramp)
        else:
            self._gate = max(0.0, self._gate - ramp)
        self.law_voltage_v = out
        # The slew step is per command (one sample of the rig), never per stamp difference: a gap in the
        # stamps does not let the command jump (safety.py).
        voltage = self.safety.limit(out * self._gate if valid else 0.0, interval_s, min(interval_s, self.period_s))
        self.power.update(voltage, interval_s)
        self.samples += 1
        if abs(voltage) > self.peak_voltage_v:
            self.peak_voltage_v = abs(voltage)
        return voltage

    def watchdog_trip(self) -> None:
        """Strain stopped arriving: counted; the way to 0 V is :meth:`watchdog_ramp`."""
        self.safety.trip()

    def watchdog_ramp(self) -> float:
        """The next command (V) of the way to 0 V while no strain arrives: one slew step of one sample period.

        The law's state is kept; when strain returns, :meth:`step` limits the
        law's command from wherever the ramp got (no step in either direction).
        """
        voltage = self.safety.ramp_to_zero(self.period_s)
        self.power.update(voltage, self.period_s)
        return voltage

    @property
    def transferring(self) -> bool:
        """True while a law change or an enable/disable ramp is in progress."""
        return self._outgoing is not None or self._gate not in (0.0, 1.0)

    def status(self) -> dict[str, Any]:
        """Counters and current values, for /diagnostics."""
        s = self.safety
        f = self.law.filter_frequency_hz
        return {
            "law": self.settings.law,
            "enabled": self.settings.enabled,
            "samples": self.samples,
            "command_v": s.voltage_v,
            "peak_voltage_v": self.peak_voltage_v,
            "saturation_time_s": s.saturation_time_s,
            "amplitude_limit_hits": s.amplitude_limit_hits,
            "slew_limit_hits": s.slew_limit_hits,
            "invalid_samples": s.invalid_samples,
            "invalid_commands": s.invalid_commands,
            "watchdog_trips": s.watchdog_trips,
            "power_w": self.power.power_w,
            "mean_abs_power_w": self.power.mean_abs_power_w,
            "peak_power_w": self.power.peak_power_w,
            "velocity_ue_per_s": self.velocity_ue_per_s,
            "tracked_frequency_hz": self.tracker.frequency_hz if self.tracker.frequency_hz is not None else "unlocked",
            "filter_frequency_hz": f if f is not None else "-",
            "applied_events": self.applied_events,
            "rejected_events": self.rejected_events,
            "irregular_intervals": self.irregular_intervals,
        }


def make_controllers(plant: PlantParameters, rig: Sampling, parameters: Mapping[str, Any] | None = None,
                     setup_parameters: Mapping[str, Any] | None = None,
                     tails: Iterable[str] = TAILS) -> dict[str, TailControllerCore]:
    """One core per tail, as the node would start it for this plant and rig, with parameters changed.

    ``rig`` is what the controllers take from the rig description (its
    sample rate and acquisition filter): a ``RigDescription``, or the
    simulator's ``RigConfig``. ``parameters`` are run-time (settings) names, ``setup_parameters`` the
    read-only ones, both flat (``cubic_velocity.gain_s_per_ue2``,
    ``safety.voltage_limit_v``). The result plugs into
    :func:`tail_model.simulation.simulate` as its ``controllers``.
    """
    out = {}
    for tail in tails:
        setup = setup_with_parameters(default_setup(tail, plant), dict(setup_parameters or {}))
        settings = with_parameters(default_settings(tail, plant), dict(parameters or {}))
        out[tail] = TailControllerCore(tail, setup, settings, rig)
    return out
