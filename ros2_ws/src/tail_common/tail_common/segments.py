"""Excitation segments: what the signal generator tells the rig, and how the rig evaluates it.

The excitation generator expands its program into consecutive *segments*,
each valid over ``[start_ns, end_ns)`` of rig time: a sine of given amplitude,
frequency and starting phase, a block of sampled values held over their
sample period (random input), or nothing; plus the events (plucks, hammer
hits, controller changes) that fall inside it. A segment is published ahead
of the time it applies, so the plant evaluates the excitation exactly at its
integration stage times -- like a signal generator that keeps producing a
continuous sine -- and waits only when it reaches a time no segment covers
yet.

On the wire a segment is a versioned JSON document in a ``std_msgs/String``
(common_interfaces has no structured type for it, and the project uses no
custom interfaces). It is a low-rate control-plane message (one per sweep
step). Text from the topic is untrusted: :func:`decode` turns anything that
is not a valid segment -- not JSON, too long or too deeply nested
(:func:`tail_common.json_documents.decode_document`), an unknown or missing
field, a value of the wrong type, a non-finite number, an event outside its
segment -- into one :class:`ConfigError`, never another exception, so a node
drops and counts it. A segment names the session it belongs to
(``session_id``, :mod:`tail_common.session`); empty in a ROS-free
simulation.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from typing import Any, Callable

from .errors import ConfigError
from .json_documents import decode_document
from .parameters import TAILS

__all__ = [
    "SCHEMA",
    "OUTPUTS",
    "WAVEFORMS",
    "Event",
    "StepInfo",
    "Segment",
    "encode",
    "decode",
    "segment_forcing",
    "hammer_force",
    "hammer_impulse",
    "shifted",
    "check_controller_event",
]

SCHEMA = "tail_excitation_segment/1"
#: ``shaker``: base acceleration ab(t) in g (parametric); ``exciter``: direct force on each tail.
OUTPUTS = ("shaker", "exciter")
WAVEFORMS = ("zero", "sine", "samples")
EVENT_KINDS = ("pluck", "hammer", "controller")
#: end_ns of a segment that lasts until the next one arrives (the program's end).
OPEN_END = -1
#: Most events one segment may carry, longest hammer pulse and largest time (ns, ~3000 years) a segment
#: may name: beyond them a document is not a program's (the programs' own limits are far below).
MAX_EVENTS = 100_000
MAX_HAMMER_S = 1.0
MAX_NS = 10**20


@dataclasses.dataclass(frozen=True)
class Event:
    """A disturbance at one instant of rig time.

    ``pluck``: the tail is pulled to ``strain_ue`` (with ``velocity_ue_per_s``)
    and released at the first sample at or after ``t_ns``.
    ``hammer``: a half-sine force pulse of ``peak_force_ue_per_s2`` lasting
    ``duration_s`` starting at ``t_ns``; ``hit`` numbers the hits of a series,
    ``rebound`` marks a deliberate double hit.
    ``controller``: the tail's controller switches its law's output on or off
    (``enabled``; None = unchanged) and/or sets controller-node parameters
    (``parameters``: (name, value) pairs, JSON scalars), at the first sample
    whose stamp is >= ``t_ns``, before computing that sample's command. The
    plant ignores it; the controller validates the names and values
    (tail_controllers.settings). A program event for both tails becomes one
    event per tail.
    """

    kind: str
    t_ns: int
    tail: str
    strain_ue: float = 0.0
    velocity_ue_per_s: float = 0.0
    peak_force_ue_per_s2: float = 0.0
    duration_s: float = 0.0
    hit: int = 0
    rebound: bool = False
    enabled: bool | None = None
    parameters: tuple = ()


@dataclasses.dataclass(frozen=True)
class StepInfo:
    """Which step of the program a segment belongs to (for progress and offline summaries)."""

    index: int
    count: int
    kind: str
    stage: str  # "settle", "measure" or "run"
    label: str
    frequency_hz: float = 0.0
    amplitude_g: float = 0.0
    direction: str = ""


@dataclasses.dataclass(frozen=True)
class Segment:
    """Excitation over ``[start_ns, end_ns)``; ``end_ns == OPEN_END`` means until further notice.

    ``amplitude_g`` is base acceleration for the shaker and the exciter's
    quoted "g" for the exciter (the plant converts it with
    ``exciter_force_ue_per_s2_per_g``); the exciter drives tail i with
    ``tail_gain[i]`` and an extra phase ``tail_phase_rad[i]``. ``phase_rad`` is
    the sine's phase at ``start_ns``. Sampled values (``samples_g``, one
    channel for the shaker, right and left for the exciter) are held for
    ``sample_period_ns`` each.
    """

    index: int
    start_ns: int
    end_ns: int
    output: str
    waveform: str
    amplitude_g: float = 0.0
    frequency_hz: float = 0.0
    phase_rad: float = 0.0
    tail_gain: tuple = (1.0, 1.0)
    tail_phase_rad: tuple = (0.0, 0.0)
    sample_period_ns: int = 0
    samples_g: tuple = ()
    events: tuple = ()
    step: StepInfo | None = None
    session_id: str = ""

    def covers(self, t_ns: int) -> bool:
        """True if rig time ``t_ns`` falls inside the segment."""
        return self.start_ns <= t_ns and (self.end_ns == OPEN_END or t_ns < self.end_ns)

    def phase_at(self, t_ns: int) -> float:
        """Sine phase at ``t_ns`` (rad, wrapped), for phase-continuous successors."""
        return math.fmod(self.phase_rad + 2.0 * math.pi * self.frequency_hz * (t_ns - self.start_ns) * 1e-9,
                         2.0 * math.pi)


def shifted(segment: Segment, offset_ns: int) -> Segment:
    """The same segment ``offset_ns`` later (a program started at rig time ``offset_ns``)."""
    if offset_ns == 0:
        return segment
    return dataclasses.replace(
        segment,
        start_ns=segment.start_ns + offset_ns,
        end_ns=OPEN_END if segment.end_ns == OPEN_END else segment.end_ns + offset_ns,
        events=tuple(dataclasses.replace(e, t_ns=e.t_ns + offset_ns) for e in segment.events),
    )


def _event_dict(e: Event) -> dict:
    return dataclasses.asdict(e)


def encode(segment: Segment) -> str:
    """JSON text of a segment (floats round-trip exactly)."""
    doc = dataclasses.asdict(segment)
    doc["tail_gain"] = list(segment.tail_gain)
    doc["tail_phase_rad"] = list(segment.tail_phase_rad)
    doc["samples_g"] = [list(ch) for ch in segment.samples_g]
    doc["events"] = [_event_dict(e) for e in segment.events]
    return json.dumps({"schema": SCHEMA, **doc}, separators=(",", ":"))


def _strict(cls, data: Any, where: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a JSON object")
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown field {unknown[0]!r:.60} (schema {SCHEMA})")
    missing = [n for n, f in names.items() if n not in data and f.default is dataclasses.MISSING]
    if missing:
        raise ConfigError(f"{where}: missing field {missing[0]!r} (schema {SCHEMA})")
    hints = typing.get_type_hints(cls)
    for name, value in data.items():
        _check_type(value, hints[name], f"{where} field {name!r}")
    return data


def _check_type(value: Any, annotation: Any, where: str) -> None:
    """Refuse a JSON value that is not of the field's type (bool is no number; numbers must be finite)."""
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{where} must be a finite number")
    elif annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer")
    elif annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string")
    elif annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false")
    elif annotation is tuple:
        if not isinstance(value, list):
            raise ConfigError(f"{where} must be a list")
    elif value is not None:  # ``X | None``: a nested object or a tri-state
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if args == [bool] and not isinstance(value, bool):
            raise ConfigError(f"{where} must be true, false or null")
        if args and dataclasses.is_dataclass(args[0]) and not isinstance(value, dict):
            raise ConfigError(f"{where} must be a JSON object or null")


def _numbers(values: Any, where: str, count: int | None = None) -> tuple:
    if not isinstance(values, list) or (count is not None and len(values) != count):
        raise ConfigError(f"{where} must be a list of {count if count is not None else 'some'} finite numbers")
    for x in values:
        _check_type(x, float, where)
    return tuple(float(x) for x in values)


def _event(doc: dict) -> Event:
    parameters = doc.get("parameters", [])
    if not isinstance(parameters, list) or not all(isinstance(p, list) and len(p) == 2 for p in parameters):
        raise ConfigError("excitation segment event parameters must be a list of [name, value] pairs")
    return Event(**{**doc, "parameters": tuple((name, value) for name, value in parameters)})


def decode(text: Any) -> Segment:
    """Parse and check a segment; raises :class:`ConfigError` with a one-line reason for anything else."""
    doc = decode_document(text, SCHEMA, "excitation segment")
    try:
        _strict(Segment, doc, "excitation segment")
        events = doc.get("events", [])
        if len(events) > MAX_EVENTS:
            raise ConfigError(f"excitation segment holds {len(events)} events; accepted: at most {MAX_EVENTS}")
        events = tuple(_event(_strict(Event, e, "excitation segment event")) for e in events)
        step = doc.get("step")
        samples = doc.get("samples_g", [])
        if len(samples) > 2:
            raise ConfigError("excitation segment samples_g must hold 1 or 2 channels")
        seg = Segment(
            **{
                **doc,
                "tail_gain": _numbers(doc.get("tail_gain", [1.0, 1.0]), "excitation segment tail_gain", 2),
                "tail_phase_rad": _numbers(doc.get("tail_phase_rad", [0.0, 0.0]), "excitation segment tail_phase_rad",
                                           2),
                "samples_g": tuple(_numbers(ch, "excitation segment samples_g") for ch in samples),
                "events": events,
                "step": StepInfo(**_strict(StepInfo, step, "excitation segment step")) if step is not None else None,
            }
        )
        _check(seg)
    except ConfigError:
        raise
    except (TypeError, ValueError, OverflowError, RecursionError, AttributeError, KeyError) as err:
        # (a shape the checks above do not name; never an exception other than ConfigError)
        raise ConfigError(f"excitation segment is malformed ({type(err).__name__}: {str(err)[:80]})") from None
    return seg


def _check(seg: Segment) -> None:
    for name in ("index", "start_ns", "end_ns", "sample_period_ns"):
        if isinstance(getattr(seg, name), bool) or not isinstance(getattr(seg, name), int):
            raise ConfigError(f"excitation segment field {name!r} must be an integer")
        if abs(getattr(seg, name)) > MAX_NS:
            raise ConfigError(f"excitation segment field {name!r} = {getattr(seg, name)} is beyond any rig time")
    if seg.index < 0 or seg.start_ns < 0:
        raise ConfigError(f"excitation segment index {seg.index} and start_ns {seg.start_ns} must be >= 0")
    for name in ("amplitude_g", "frequency_hz", "phase_rad"):
        value = getattr(seg, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"excitation segment field {name!r} must be a finite number")
    if seg.output not in OUTPUTS:
        raise ConfigError(f"excitation segment output {seg.output!r}; accepted: {', '.join(OUTPUTS)}")
    if seg.waveform not in WAVEFORMS:
        raise ConfigError(f"excitation segment waveform {seg.waveform!r}; accepted: {', '.join(WAVEFORMS)}")
    if seg.end_ns != OPEN_END and seg.end_ns <= seg.start_ns:
        raise ConfigError(f"excitation segment {seg.index} ends ({seg.end_ns} ns) before it starts ({seg.start_ns} ns)")
    if seg.waveform == "samples":
        channels = 1 if seg.output == "shaker" else 2
        if seg.sample_period_ns <= 0 or len(seg.samples_g) != channels:
            raise ConfigError(f"excitation segment {seg.index}: samples need {channels} channel(s) and a period > 0")
        lengths = {len(ch) for ch in seg.samples_g}
        if (len(lengths) != 1 or seg.end_ns == OPEN_END
                or lengths.pop() * seg.sample_period_ns < seg.end_ns - seg.start_ns):
            raise ConfigError(f"excitation segment {seg.index}: sample blocks must cover the whole segment")
    for e in seg.events:
        if e.kind not in EVENT_KINDS:
            raise ConfigError(f"excitation event kind {e.kind!r:.40}; accepted: {', '.join(EVENT_KINDS)}")
        if not seg.covers(e.t_ns):
            raise ConfigError(f"excitation event at {e.t_ns} ns lies outside segment {seg.index}")
        if e.kind in ("pluck", "hammer") and e.tail not in TAILS:
            raise ConfigError(f"excitation {e.kind} event tail {e.tail!r:.40}; accepted: {', '.join(TAILS)}")
        if e.kind == "hammer" and not (0.0 < e.duration_s <= MAX_HAMMER_S):
            raise ConfigError(f"excitation hammer event duration_s = {e.duration_s!r} must be in "
                              f"(0, {MAX_HAMMER_S:g}] s")
        if e.kind == "controller":
            check_controller_event(e.tail, e.enabled, e.parameters, "excitation segment controller event")


def check_controller_event(tail: str, enabled, parameters: tuple, where: str) -> None:
    """Shape of a controller event: a tail, enabled None/true/false, (name, JSON scalar) pairs, not empty.

    The names and values are the controller's to judge (it refuses unknown ones).
    """
    if tail not in ("right", "left"):
        raise ConfigError(f"{where}: tail = {tail!r}; accepted: right, left")
    if enabled is not None and not isinstance(enabled, bool):
        raise ConfigError(f"{where}: enabled = {enabled!r} must be true or false (or omitted)")
    names = [name for name, _ in parameters]
    for name, value in parameters:
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{where}: parameter name {name!r} must be a non-empty string")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{where}: parameter {name} = {value!r} is not finite")
        if not isinstance(value, (bool, int, float, str)):
            raise ConfigError(f"{where}: parameter {name} = {value!r} must be a number, true/false or a string")
    if len(set(names)) != len(names):
        raise ConfigError(f"{where}: a parameter is set twice")
    if enabled is None and not parameters:
        raise ConfigError(f"{where}: give enabled and/or parameters")


_ZERO = (0.0, 0.0, 0.0)


def segment_forcing(seg: Segment, exciter_force_ue_per_s2_per_g: float, t_step_ns: int) -> Callable[[float], tuple]:
    """Forcing function ``t_s -> (ab_g, d1, d2)`` of ``seg`` for the step starting at ``t_step_ns``.

    Sines are evaluated at the stage time itself; sampled values are held over
    the whole integration step that starts at ``t_step_ns``.
    """
    if seg.waveform == "zero" or (seg.waveform == "sine" and seg.amplitude_g == 0.0):
        return lambda t: _ZERO
    if seg.waveform == "samples":
        i = (t_step_ns - seg.start_ns) // seg.sample_period_ns
        if seg.output == "shaker":
            held = (seg.samples_g[0][i], 0.0, 0.0)
        else:
            k = exciter_force_ue_per_s2_per_g
            held = (0.0, k * seg.tail_gain[0] * seg.samples_g[0][i], k * seg.tail_gain[1] * seg.samples_g[1][i])
        return lambda t: held
    w = 2.0 * math.pi * seg.frequency_hz
    t0 = seg.start_ns * 1e-9
    phase = seg.phase_rad
    amplitude = seg.amplitude_g
    cos = math.cos
    if seg.output == "shaker":
        return lambda t: (amplitude * cos(w * (t - t0) + phase), 0.0, 0.0)
    f1 = exciter_force_ue_per_s2_per_g * amplitude * seg.tail_gain[0]
    f2 = exciter_force_ue_per_s2_per_g * amplitude * seg.tail_gain[1]
    p1 = phase + seg.tail_phase_rad[0]
    p2 = phase + seg.tail_phase_rad[1]
    return lambda t: (0.0, f1 * cos(w * (t - t0) + p1), f2 * cos(w * (t - t0) + p2))


def hammer_impulse(event: Event, a_s: float, b_s: float) -> float:
    """Integral of the hammer pulse's force over [a_s, b_s], ue/s (exact)."""
    t0 = event.t_ns * 1e-9
    lo, hi = max(a_s, t0), min(b_s, t0 + event.duration_s)
    if hi <= lo:
        return 0.0
    k = math.pi / event.duration_s
    return event.peak_force_ue_per_s2 / k * (math.cos(k * (lo - t0)) - math.cos(k * (hi - t0)))


def hammer_force(event: Event, t_s: float) -> float:
    """Half-sine hammer pulse force (ue/s^2) at ``t_s``; zero outside the pulse (and for other event kinds)."""
    if event.kind != "hammer":
        return 0.0
    tau = t_s - event.t_ns * 1e-9
    if tau < 0.0 or tau > event.duration_s:
        return 0.0
    return event.peak_force_ue_per_s2 * math.sin(math.pi * tau / event.duration_s)
