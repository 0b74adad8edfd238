"""Excitation programs: the lab's signal generator and experiment schedule, ROS-free.

A program is a YAML document::

    excitation_program:
      output: shaker          # shaker: base acceleration (parametric); exciter: exciter PZTs (direct)
      seed: 1                 # random steps draw from this seed
      steps:                  # run one after another
        - kind: sine
          amplitude_g: 3.0
          frequency_hz: 18.0
          duration_s: 60.0    # 0 = until stopped (last step only)
        - kind: frequency_sweep
          amplitude_g: 3.2
          start_hz: 15.5
          stop_hz: 18.5
          step_hz: 0.1
          direction: up_down
          settle_s: 20.0      # dwell = settle, then measure
          measure_s: 5.0
      events:                 # at absolute program times, on top of the steps
        - kind: pluck
          at_s: 1.0
          tail: right
          strain_ue: 5.0
        - kind: controller    # the tails' controllers change at that instant
          at_s: 20.0
          tail: both          # right | left | both
          enabled: true       # optional: switch the law's output on/off (bumpless)
          parameters:         # optional: controller-node parameters to set
            law: cubic_velocity

Step kinds: ``sine``, ``frequency_sweep``, ``amplitude_sweep``, ``random``,
``quiet``; event kinds: ``pluck``, ``hammer``, ``controller``. Every field is
listed, with its unit and range, in the dataclasses below. A sine keeps its phase continuous
across steps (a signal generator retuned in place) unless a step sets
``phase_rad``.

:meth:`ExcitationProgram.segments` expands the program into the
:class:`~tail_common.segments.Segment` stream the generator node publishes
and the ROS-free simulation consumes.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Any, Iterator, Mapping

import numpy as np
import yaml
from scipy import signal

from tail_common.acquisition import check_sample_rate_hz
from tail_common.config import from_mapping, param, to_mapping, validate
from tail_common.errors import ConfigError
from tail_common.files import load_yaml_file
from tail_common.parameters import TAILS
from tail_common.segments import OPEN_END, OUTPUTS, Event, Segment, StepInfo, check_controller_event

__all__ = [
    "SineStep",
    "FrequencySweepStep",
    "AmplitudeSweepStep",
    "RandomStep",
    "QuietStep",
    "PluckEvent",
    "HammerEvent",
    "ControllerEvent",
    "ExcitationProgram",
    "load_program",
    "program_from_mapping",
    "sine_program",
    "program_to_mapping",
    "write_program",
]

DIRECTIONS = ("up", "down", "up_down", "down_up")


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


#: Most points a sweep may have and longest program accepted (s): far beyond any experiment (the presets
#: have at most 81 points and 47 min), so that a typo (``step_hz: 1e-9``, ``duration_s: 1e7``) is refused in
#: one line at once instead of hanging or exhausting memory in the run that follows.
MAX_SWEEP_POINTS = 100_000
MAX_PROGRAM_S = 1.0e6


def _check_points(kind: str, start: float, stop: float, step: float, unit: str) -> None:
    points = math.floor(abs(stop - start) / step + 1e-9) + 1
    if points > MAX_SWEEP_POINTS:
        raise ConfigError(f"{kind} from {start:g} to {stop:g} {unit} in steps of {step:g} {unit} has {points:.3g} "
                          f"points; accepted: at most {MAX_SWEEP_POINTS} (raise the step)")


@dataclasses.dataclass(frozen=True)
class SineStep:
    """A steady sine."""

    amplitude_g: float = param(description="amplitude (base acceleration, or exciter 'g')", unit="g", ge=0.0)
    frequency_hz: float = param(description="excitation frequency", unit="Hz", gt=0.0)
    duration_s: float = param(0.0, description="length; 0 = until stopped (last step only)", unit="s", ge=0.0)
    phase_rad: float = param(math.nan, description="phase at the step's start; omitted = continuous", unit="rad")
    kind: str = param("sine", description="step kind", choices=("sine",))

    def __post_init__(self) -> None:
        if not math.isnan(self.phase_rad):
            validate(self)
        else:
            validate(dataclasses.replace(self, phase_rad=0.0))


@dataclasses.dataclass(frozen=True)
class FrequencySweepStep:
    """Stepped sine at constant amplitude: at each frequency settle, then measure."""

    amplitude_g: float = param(description="amplitude", unit="g", ge=0.0)
    start_hz: float = param(description="first frequency", unit="Hz", gt=0.0)
    stop_hz: float = param(description="last frequency (included when on the grid)", unit="Hz", gt=0.0)
    step_hz: float = param(description="frequency increment", unit="Hz", gt=0.0)
    settle_s: float = param(description="dwell before measuring at each step", unit="s", gt=0.0)
    measure_s: float = param(description="measurement window at each step", unit="s", gt=0.0)
    direction: str = param("up", description="sweep direction", choices=DIRECTIONS)
    kind: str = param("frequency_sweep", description="step kind", choices=("frequency_sweep",))

    def __post_init__(self) -> None:
        validate(self)
        _check_points("frequency_sweep", self.start_hz, self.stop_hz, self.step_hz, "Hz")


@dataclasses.dataclass(frozen=True)
class AmplitudeSweepStep:
    """Stepped amplitude at constant frequency (force-response curves, ch. 2.4.3)."""

    frequency_hz: float = param(description="excitation frequency", unit="Hz", gt=0.0)
    start_g: float = param(description="first amplitude", unit="g", ge=0.0)
    stop_g: float = param(description="last amplitude", unit="g", ge=0.0)
    step_g: float = param(description="amplitude increment", unit="g", gt=0.0)
    settle_s: float = param(description="dwell before measuring at each step", unit="s", gt=0.0)
    measure_s: float = param(description="measurement window at each step", unit="s", gt=0.0)
    direction: str = param("up", description="sweep direction", choices=DIRECTIONS)
    kind: str = param("amplitude_sweep", description="step kind", choices=("amplitude_sweep",))

    def __post_init__(self) -> None:
        validate(self)
        _check_points("amplitude_sweep", self.start_g, self.stop_g, self.step_g, "g")


@dataclasses.dataclass(frozen=True)
class RandomStep:
    """Seeded random input, sampled and held (a signal generator's noise output)."""

    rms_g: float = param(description="rms of the signal", unit="g", gt=0.0)
    duration_s: float = param(description="length", unit="s", gt=0.0)
    distribution: str = param("gaussian", description="amplitude distribution", choices=("gaussian", "uniform"))
    bandwidth_hz: float = param(
        0.0, description="4th-order Butterworth band limit; 0 = white up to Nyquist", unit="Hz", ge=0.0
    )
    sample_rate_hz: float = param(2000.0, description="output sample rate of the generator", unit="Hz", gt=0.0)
    block_s: float = param(1.0, description="length of each published block", unit="s", gt=0.0, le=10.0)
    kind: str = param("random", description="step kind", choices=("random",))

    def __post_init__(self) -> None:
        validate(self)
        check_sample_rate_hz(self.sample_rate_hz, "random.sample_rate_hz")
        if self.bandwidth_hz and not self.bandwidth_hz < 0.5 * self.sample_rate_hz:
            raise ConfigError(
                f"random.bandwidth_hz = {self.bandwidth_hz:g} must be below Nyquist ({0.5 * self.sample_rate_hz:g} Hz)"
            )


@dataclasses.dataclass(frozen=True)
class QuietStep:
    """No output (free decay, modal tests with the hammer)."""

    duration_s: float = param(description="length; 0 = until stopped (last step only)", unit="s", ge=0.0)
    kind: str = param("quiet", description="step kind", choices=("quiet",))

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class PluckEvent:
    """Pull one tail to a strain and release it."""

    at_s: float = param(description="program time of the release", unit="s", ge=0.0)
    tail: str = param(description="which tail", choices=TAILS)
    strain_ue: float = param(description="strain the tail is released from", unit="ue")
    velocity_ue_per_s: float = param(0.0, description="strain rate at release (a flick)", unit="ue/s")
    kind: str = param("pluck", description="event kind", choices=("pluck",))

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class HammerEvent:
    """Impact-hammer hits: half-sine force pulses on one tail, optionally a series."""

    at_s: float = param(description="program time of the first hit", unit="s", ge=0.0)
    tail: str = param(description="which tail", choices=TAILS)
    peak_force_ue_per_s2: float = param(description="peak force of the pulse (model units)", unit="ue/s^2", gt=0.0)
    pulse_duration_s: float = param(0.002, description="pulse length (tip hardness)", unit="s", gt=0.0, le=0.1)
    count: int = param(1, description="hits in the series (averaged in an FRF)", ge=1)
    interval_s: float = param(0.0, description="time between hits of the series", unit="s", ge=0.0)
    double_hit_delay_s: float = param(
        0.0, description="if > 0, each hit rebounds after this delay (to test double-hit rejection)", unit="s", ge=0.0
    )
    double_hit_ratio: float = param(0.5, description="rebound peak / first peak", unit="-", gt=0.0, le=1.0)
    kind: str = param("hammer", description="event kind", choices=("hammer",))

    def __post_init__(self) -> None:
        validate(self)
        if self.count > 1 and not self.interval_s > self.pulse_duration_s:
            raise ConfigError(
                f"hammer.interval_s = {self.interval_s:g} must exceed pulse_duration_s = {self.pulse_duration_s:g} "
                f"for a series of {self.count} hits"
            )

    def hits(self) -> list[Event]:
        """The individual pulses of the series, rebounds included."""
        out = []
        for i in range(self.count):
            t = self.at_s + i * self.interval_s
            out.append(Event("hammer", _ns(t), self.tail, peak_force_ue_per_s2=self.peak_force_ue_per_s2,
                             duration_s=self.pulse_duration_s, hit=i))
            if self.double_hit_delay_s > 0.0:
                out.append(Event("hammer", _ns(t + self.double_hit_delay_s), self.tail,
                                 peak_force_ue_per_s2=self.double_hit_ratio * self.peak_force_ue_per_s2,
                                 duration_s=self.pulse_duration_s, hit=i, rebound=True))
        return out


#: Tails a controller event may name.
CONTROLLER_EVENT_TAILS = TAILS + ("both",)


@dataclasses.dataclass(frozen=True)
class ControllerEvent:
    """Change a tail's controller at one instant: switch its law's output on/off and/or set parameters.

    Applied by the controller at the first sample whose stamp is >= ``at_s``,
    before that sample's command (deterministic in lockstep). In a file,
    ``parameters`` is a mapping of controller-node parameter names to
    values (JSON scalars); here it is a tuple of (name, value) pairs. The
    controller refuses unknown names and bad values (tail_controllers.settings).
    """

    at_s: float = param(description="program time of the change", unit="s", ge=0.0)
    tail: str = param(description="which controller: right, left or both", choices=CONTROLLER_EVENT_TAILS)
    enabled: bool | None = param(None, description="switch the law's output on/off (bumpless); omitted = unchanged")
    parameters: tuple = param((), description="controller-node parameters set at that instant, (name, value) pairs")
    kind: str = param("controller", description="event kind", choices=("controller",))

    def __post_init__(self) -> None:
        if isinstance(self.at_s, bool) or not isinstance(self.at_s, (int, float)) or not (
                math.isfinite(self.at_s) and self.at_s >= 0.0):
            raise ConfigError(f"at_s = {self.at_s!r} is out of range; accepted: >= 0 (s)")
        object.__setattr__(self, "at_s", float(self.at_s))
        if self.tail not in CONTROLLER_EVENT_TAILS:
            raise ConfigError(f"tail = {self.tail!r} is not accepted; accepted: one of "
                              + ", ".join(repr(t) for t in CONTROLLER_EVENT_TAILS))
        if self.kind != "controller":
            raise ConfigError(f"kind = {self.kind!r}; accepted: 'controller'")
        object.__setattr__(self, "parameters", tuple(tuple(p) for p in self.parameters))
        check_controller_event(TAILS[0], self.enabled, self.parameters, "controller event")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str) -> "ControllerEvent":
        """Build from a program file's event mapping, strictly (unknown fields are refused)."""
        allowed = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise ConfigError(f"unknown field {where}.{unknown[0]}; accepted fields: {', '.join(sorted(allowed))}")
        for name in ("at_s", "tail"):
            if name not in data:
                raise ConfigError(f"missing field {where}.{name}")
        parameters = data.get("parameters") or {}
        if not isinstance(parameters, Mapping):
            raise ConfigError(f"{where}.parameters must be a mapping of parameter names to values")
        try:
            return cls(at_s=data["at_s"], tail=data["tail"], enabled=data.get("enabled"),
                       parameters=tuple(parameters.items()))
        except ConfigError as err:
            raise ConfigError(f"{where}.{err}".replace(f"{where}.controller event: ", f"{where}: ")) from None

    def events(self) -> list[Event]:
        """One segment event per tail named."""
        tails = TAILS if self.tail == "both" else (self.tail,)
        return [Event("controller", _ns(self.at_s), t, enabled=self.enabled, parameters=self.parameters)
                for t in tails]

    def to_mapping(self) -> dict:
        """The mapping a program file holds (inverse of :meth:`from_mapping`)."""
        out: dict = {"kind": self.kind, "at_s": self.at_s, "tail": self.tail}
        if self.enabled is not None:
            out["enabled"] = self.enabled
        if self.parameters:
            out["parameters"] = dict(self.parameters)
        return out


STEP_KINDS = {
    "sine": SineStep,
    "frequency_sweep": FrequencySweepStep,
    "amplitude_sweep": AmplitudeSweepStep,
    "random": RandomStep,
    "quiet": QuietStep,
}
EVENT_KINDS = {"pluck": PluckEvent, "hammer": HammerEvent, "controller": ControllerEvent}


def _grid(start: float, stop: float, step: float, direction: str) -> list[float]:
    """Sweep points from start to stop inclusive (to 1e-9 of a step), in the requested direction."""
    lo, hi = min(start, stop), max(start, stop)
    n = int(math.floor((hi - lo) / step + 1e-9))
    up = [round(lo + i * step, 12) for i in range(n + 1)]
    down = up[::-1]
    return {"up": up, "down": down, "up_down": up + down[1:], "down_up": down + up[1:]}[direction]


@dataclasses.dataclass(frozen=True)
class ExcitationProgram:
    """A complete excitation program; see the module docstring for the file format."""

    output: str = param("shaker", description="shaker (parametric) or exciter (direct)", choices=OUTPUTS)
    seed: int = param(0, description="seed of the random steps", ge=0)
    tail_gain: tuple[float, ...] = param((1.0, 1.0), description="exciter drive of (right, left) per unit amplitude")
    tail_phase_rad: tuple[float, ...] = param((0.0, 0.0), description="exciter phase of (right, left)", unit="rad")
    steps: tuple = param((), description="steps, run in order")
    events: tuple = param((), description="plucks, hammer hits and controller changes at absolute program times")

    def __post_init__(self) -> None:
        if self.output not in OUTPUTS:
            raise ConfigError(f"output = {self.output!r}; accepted: {', '.join(OUTPUTS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed = {self.seed!r} must be an integer >= 0")
        for name in ("tail_gain", "tail_phase_rad"):
            value = getattr(self, name)
            if len(value) != 2 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in value):
                raise ConfigError(f"{name} = {value!r} must be two finite numbers (right, left)")
        if not self.steps:
            raise ConfigError("steps is empty; give at least one step (e.g. kind: quiet)")
        for i, s in enumerate(self.steps):
            if type(s) not in STEP_KINDS.values():
                raise ConfigError(f"steps[{i}] is not a step")
            if getattr(s, "duration_s", 1.0) == 0.0 and i != len(self.steps) - 1:
                raise ConfigError(f"steps[{i}].duration_s = 0 (until stopped) is only allowed for the last step")
        end = self.duration_s
        if end is not None and end > MAX_PROGRAM_S:
            raise ConfigError(f"the program lasts {end:.4g} s; accepted: at most {MAX_PROGRAM_S:g} s "
                              f"({MAX_PROGRAM_S / 86400:.1f} days); shorten its steps")
        for i, e in enumerate(self.events):
            if type(e) not in EVENT_KINDS.values():
                raise ConfigError(f"events[{i}] is not an event")
            last = e.at_s
            if isinstance(e, HammerEvent):
                last = max(h.t_ns for h in e.hits()) * 1e-9 + e.pulse_duration_s
            if end is not None and last >= end:
                raise ConfigError(
                    f"events[{i}] ({e.kind} at {e.at_s:g} s, ends {last:g} s) falls after the program's end at "
                    f"{end:g} s; move it earlier or lengthen the steps"
                )

    @property
    def duration_s(self) -> float | None:
        """Total length in s, or None if the last step runs until stopped."""
        return None if self._end_ns() == OPEN_END else self._end_ns() * 1e-9

    def _end_ns(self) -> int:
        t = 0
        for s in self.steps:
            if isinstance(s, (SineStep, QuietStep)):
                if s.duration_s == 0.0:
                    return OPEN_END
                t += _ns(s.duration_s)
            elif isinstance(s, RandomStep):
                t += _ns(s.duration_s)
            else:
                points = len(_grid(*self._sweep_range(s), s.direction))
                t += points * (_ns(s.settle_s) + _ns(s.measure_s))
        return t

    @staticmethod
    def _sweep_range(s) -> tuple[float, float, float]:
        if isinstance(s, FrequencySweepStep):
            return s.start_hz, s.stop_hz, s.step_hz
        return s.start_g, s.stop_g, s.step_g

    def peak_amplitude_g(self) -> float:
        """Largest sine amplitude of the program's steps, g (random steps, whose peaks are not bounded, aside)."""
        peak = 0.0
        for s in self.steps:
            if isinstance(s, (SineStep, FrequencySweepStep)):
                peak = max(peak, s.amplitude_g)
            elif isinstance(s, AmplitudeSweepStep):
                peak = max(peak, s.start_g, s.stop_g)
        return peak

    def step_count(self) -> int:
        """Number of program steps, each sweep point counting as one."""
        return sum(
            len(_grid(*self._sweep_range(s), s.direction))
            if isinstance(s, (FrequencySweepStep, AmplitudeSweepStep))
            else 1
            for s in self.steps
        )

    def segments(self) -> Iterator[Segment]:
        """Expand the program into consecutive segments, lazily (random blocks are drawn as they go).

        The last segment is open-ended: the output after the program is zero
        (or the last step's sine, if it runs until stopped).
        """
        return _Expansion(self).run()


class _Expansion:
    """State of one expansion of a program into segments (time, phase, indices)."""

    def __init__(self, program: ExcitationProgram):
        self.program = program
        self.rng = np.random.default_rng(program.seed)
        hits: list[Event] = []
        for e in program.events:
            if isinstance(e, PluckEvent):
                hits.append(Event("pluck", _ns(e.at_s), e.tail, strain_ue=e.strain_ue,
                                  velocity_ue_per_s=e.velocity_ue_per_s))
            elif isinstance(e, ControllerEvent):
                hits.extend(e.events())
            else:
                hits.extend(e.hits())
        self.events = sorted(hits, key=lambda ev: ev.t_ns)
        self.count = program.step_count()
        self.index = 0
        self.t_ns = 0
        self.phase = 0.0
        self.step = 0

    def emit(self, end_ns: int, waveform: str, info: StepInfo, **fields) -> Segment:
        start = self.t_ns
        inside = tuple(e for e in self.events if start <= e.t_ns and (end_ns == OPEN_END or e.t_ns < end_ns))
        seg = Segment(index=self.index, start_ns=start, end_ns=end_ns, output=self.program.output,
                      waveform=waveform, tail_gain=tuple(self.program.tail_gain),
                      tail_phase_rad=tuple(self.program.tail_phase_rad), events=inside, step=info, **fields)
        self.index += 1
        self.t_ns = end_ns
        if waveform == "sine" and end_ns != OPEN_END:
            self.phase = seg.phase_at(end_ns)
        return seg

    def sine(self, length_s: float, info: StepInfo, amplitude: float, frequency: float,
             phase: float = math.nan) -> Segment:
        if not math.isnan(phase):
            self.phase = phase
        end = OPEN_END if length_s == 0.0 else self.t_ns + _ns(length_s)
        return self.emit(end, "sine", info, amplitude_g=amplitude, frequency_hz=frequency, phase_rad=self.phase)

    def run(self) -> Iterator[Segment]:
        p = self.program
        for s in p.steps:
            if isinstance(s, SineStep):
                info = StepInfo(self.step, self.count, "sine", "run", f"sine {s.amplitude_g:g} g {s.frequency_hz:g} Hz",
                                s.frequency_hz, s.amplitude_g)
                yield self.sine(s.duration_s, info, s.amplitude_g, s.frequency_hz, s.phase_rad)
                self.step += 1
            elif isinstance(s, QuietStep):
                info = StepInfo(self.step, self.count, "quiet", "run", "quiet")
                yield self.emit(OPEN_END if s.duration_s == 0.0 else self.t_ns + _ns(s.duration_s), "zero", info)
                self.step += 1
            elif isinstance(s, RandomStep):
                yield from self.random(s)
                self.step += 1
            else:
                yield from self.sweep(s)
        if self.t_ns != OPEN_END:
            yield self.emit(OPEN_END, "zero", StepInfo(self.count, self.count, "end", "run", "end of program"))

    def sweep(self, s) -> Iterator[Segment]:
        is_freq = isinstance(s, FrequencySweepStep)
        lo_hi = ExcitationProgram._sweep_range(s)
        grid = _grid(*lo_hi, s.direction)
        n_first = len(_grid(*lo_hi, "up"))
        unit = "Hz" if is_freq else "g"
        for j, value in enumerate(grid):
            if s.direction in ("up", "down"):
                direction = s.direction
            else:
                first, second = s.direction.split("_")
                direction = first if j < n_first else second
            frequency, amplitude = (value, s.amplitude_g) if is_freq else (s.frequency_hz, value)
            for stage, length in (("settle", s.settle_s), ("measure", s.measure_s)):
                info = StepInfo(self.step, self.count, s.kind, stage, f"{direction} {value:g} {unit}",
                                frequency, amplitude, direction)
                yield self.sine(length, info, amplitude, frequency)
            self.step += 1

    def random(self, s: RandomStep) -> Iterator[Segment]:
        info = StepInfo(self.step, self.count, "random", "run", f"random {s.rms_g:g} g rms", 0.0, s.rms_g)
        period_ns = int(round(1e9 / s.sample_rate_hz))
        channels = 1 if self.program.output == "shaker" else 2
        n_total = int(round(s.duration_s * s.sample_rate_hz))
        n_block = max(1, int(round(s.block_s * s.sample_rate_hz)))
        sos = None
        if s.bandwidth_hz > 0.0:
            # Scale the white input by the filter's noise gain so the output has rms_g.
            sos = signal.butter(4, s.bandwidth_hz, fs=s.sample_rate_hz, output="sos")
            impulse = signal.sosfilt(sos, np.r_[1.0, np.zeros(int(20 * s.sample_rate_hz / s.bandwidth_hz))])
            noise_gain = float(np.sqrt(np.sum(impulse**2)))
            zi = [np.zeros((sos.shape[0], 2)) for _ in range(channels)]
        done = 0
        while done < n_total:
            n = min(n_block, n_total - done)
            block = []
            for ch in range(channels):
                if s.distribution == "gaussian":
                    x = s.rms_g * self.rng.standard_normal(n)
                else:
                    x = s.rms_g * math.sqrt(3.0) * self.rng.uniform(-1.0, 1.0, n)
                if sos is not None:
                    x, zi[ch] = signal.sosfilt(sos, x / noise_gain, zi=zi[ch])
                block.append(tuple(float(v) for v in x))
            yield self.emit(self.t_ns + n * period_ns, "samples", info, sample_period_ns=period_ns,
                            samples_g=tuple(block))
            done += n


def program_from_mapping(data: Mapping[str, Any], *, where: str = "excitation_program") -> ExcitationProgram:
    """Build a program from a parsed YAML mapping, strictly (unknown fields are refused)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where} must be a mapping")
    allowed = {f.name for f in dataclasses.fields(ExcitationProgram)}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(f"unknown field {where}.{unknown[0]}; accepted fields: {', '.join(sorted(allowed))}")

    def build(kinds: Mapping[str, type], items: Any, name: str) -> tuple:
        if items is None:
            return ()
        if not isinstance(items, list):
            raise ConfigError(f"{where}.{name} must be a list")
        out = []
        for i, item in enumerate(items):
            here = f"{where}.{name}[{i}]"
            if not isinstance(item, Mapping) or "kind" not in item:
                raise ConfigError(f"{here} needs a kind; accepted: {', '.join(kinds)}")
            if item["kind"] not in kinds:
                raise ConfigError(f"{here}.kind = {item['kind']!r} is unknown; accepted: {', '.join(kinds)}")
            if kinds[item["kind"]] is ControllerEvent:
                out.append(ControllerEvent.from_mapping(item, here))
            else:
                out.append(from_mapping(kinds[item["kind"]], item, where=here, require_all=False))
        return tuple(out)

    fields = {k: v for k, v in data.items() if k not in ("steps", "events")}
    for key in ("tail_gain", "tail_phase_rad"):
        if key in fields:
            value = fields[key]
            if isinstance(value, Mapping):
                extra = sorted(set(value) - set(TAILS))
                if extra:
                    raise ConfigError(f"{where}.{key}.{extra[0]} is unknown; accepted: {', '.join(TAILS)}")
                value = [value.get(t, 1.0 if key == "tail_gain" else 0.0) for t in TAILS]
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"{where}.{key} must be a mapping right/left or a list of two numbers")
            fields[key] = tuple(value)
    try:
        return ExcitationProgram(
            steps=build(STEP_KINDS, data.get("steps"), "steps"),
            events=build(EVENT_KINDS, data.get("events"), "events"),
            **fields,
        )
    except ConfigError as err:
        message = str(err)
        raise ConfigError(message if message.startswith(where) else f"{where}: {message}") from None


def load_program(path: str | pathlib.Path) -> ExcitationProgram:
    """Read an excitation program file (top-level key ``excitation_program`` optional)."""
    path = pathlib.Path(path)
    doc = load_yaml_file(path, "excitation program")
    if isinstance(doc, Mapping) and set(doc) == {"excitation_program"}:
        doc = doc["excitation_program"]
    try:
        return program_from_mapping(doc)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def sine_program(amplitude_g: float, frequency_hz: float, duration_s: float = 0.0, *, output: str = "shaker",
                 plucks: tuple[PluckEvent, ...] = ()) -> ExcitationProgram:
    """A single sine (optionally with plucks): the parametric/primary resonance test."""
    return ExcitationProgram(output=output, steps=(SineStep(amplitude_g, frequency_hz, duration_s),), events=plucks)


def program_to_mapping(program: ExcitationProgram) -> dict:
    """The program as the plain mapping a program file holds (inverse of :func:`program_from_mapping`)."""

    def item(x) -> dict:
        d = to_mapping(x)
        return {k: v for k, v in d.items() if not (isinstance(v, float) and math.isnan(v))}

    return {
        "output": program.output,
        "seed": program.seed,
        "tail_gain": dict(zip(TAILS, program.tail_gain)),
        "tail_phase_rad": dict(zip(TAILS, program.tail_phase_rad)),
        "steps": [item(s) for s in program.steps],
        "events": [e.to_mapping() if isinstance(e, ControllerEvent) else item(e) for e in program.events],
    }


def write_program(path: str | pathlib.Path, program: ExcitationProgram) -> None:
    """Write a program file that :func:`load_program` reads back to an equal program."""
    pathlib.Path(path).write_text(yaml.safe_dump({"excitation_program": program_to_mapping(program)}, sort_keys=False))
