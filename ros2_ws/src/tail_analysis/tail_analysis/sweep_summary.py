"""Steady response of each tail at each program step: the response curve of a sweep, as CSV and plot.

ROS-free. Input is a sampled record ``(t_s, strain_ue)`` and the excitation
segments that produced it (from a bag's ``/excitation/segments``, or from
``ExcitationProgram.segments()`` for a live run), so the same function
summarises a live run, its bag and a replay of the bag.

Which samples count for a step (choices the dissertation leaves open):

* a sweep point (``frequency_sweep`` / ``amplitude_sweep``): its ``measure``
  stage, whole, after the ``settle`` stage the program gave it;
* a ``sine`` step: its last ``run_window_s`` seconds (or all of it, if
  shorter; an open-ended sine ends at the last sample);
* ``random`` and ``quiet`` steps have no steady harmonic and are skipped.

In each window every tail's strain is fitted with
``A cos(2 pi f_r t + phi) + offset`` (:func:`~tail_common.signal_fits.harmonic_fit`)
at the response frequency f_r = ratio x excitation frequency: 1/2 for the
principal parametric resonance (shaker output), 1 for primary resonance
(exciter output). Phases are relative to the excitation: phi - ratio x
psi, with psi the excitation's phase at t = 0; for the subharmonic response
that is defined only modulo 180 degrees (u and -u are the same solution
shifted by one excitation period), while the phase between the tails is
always defined. Below ``trivial_ue`` on both tails a step's response is
called trivial.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import pathlib
from typing import Sequence

import numpy as np

from tail_common.segments import OPEN_END, Segment
from tail_common.signal_fits import harmonic_fit, phase_difference_rad, phase_relation

__all__ = ["StepResponse", "response_ratio", "step_responses", "write_csv", "plot_response_curves", "CSV_COLUMNS"]

SWEEP_KINDS = ("frequency_sweep", "amplitude_sweep")
CSV_COLUMNS = ("step", "kind", "direction", "label", "excitation_frequency_hz", "excitation_amplitude_g",
               "response_frequency_hz", "window_start_s", "window_end_s", "samples", "right_amplitude_ue",
               "left_amplitude_ue", "right_phase_deg", "left_phase_deg", "phase_left_minus_right_deg", "relation")


@dataclasses.dataclass(frozen=True)
class StepResponse:
    """Steady response of both tails over one step's measurement window (see the module docstring)."""

    step: int
    kind: str
    direction: str
    label: str
    excitation_frequency_hz: float
    excitation_amplitude_g: float
    response_frequency_hz: float
    window_start_s: float
    window_end_s: float
    samples: int
    right_amplitude_ue: float
    left_amplitude_ue: float
    right_phase_deg: float
    left_phase_deg: float
    phase_left_minus_right_deg: float
    relation: str


def response_ratio(output: str) -> float:
    """Response frequency over excitation frequency: 1/2 on the shaker (parametric), 1 on the exciter."""
    return {"shaker": 0.5, "exciter": 1.0}[output]


def _wrap(angle_rad: float) -> float:
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))


def _windows(segments: Sequence[Segment], last_ns: int, run_window_s: float) -> list[tuple[Segment, int, int]]:
    """(segment, start_ns, end_ns) of every measured step, in program order."""
    out = []
    for seg in segments:
        info = seg.step
        if info is None or seg.waveform != "sine":
            continue
        end = last_ns + 1 if seg.end_ns == OPEN_END else seg.end_ns
        if info.kind in SWEEP_KINDS and info.stage == "measure":
            out.append((seg, seg.start_ns, end))
        elif info.kind == "sine":
            out.append((seg, max(seg.start_ns, end - int(round(run_window_s * 1e9))), end))
    return out


def step_responses(t_s: np.ndarray, strain_ue: np.ndarray, segments: Sequence[Segment], *, ratio: float,
                   run_window_s: float = 2.0, trivial_ue: float = 1.0) -> list[StepResponse]:
    """Steady amplitude and phase of each tail at each measured step (module docstring).

    Steps whose window holds fewer than 4 samples (the run ended before
    them) are left out.
    """
    t_s = np.asarray(t_s, dtype=float)
    strain_ue = np.asarray(strain_ue, dtype=float)
    t_ns = np.round(t_s * 1e9).astype(np.int64)
    rows = []
    if not len(t_ns):
        return rows
    for seg, start, end in _windows(segments, int(t_ns[-1]), run_window_s):
        inside = (t_ns >= start) & (t_ns < end)
        if inside.sum() < 4:
            continue
        f_r = ratio * seg.frequency_hz
        fits = [harmonic_fit(t_s[inside], strain_ue[inside, i], f_r) for i in range(2)]
        psi = seg.phase_rad - 2.0 * math.pi * seg.frequency_hz * seg.start_ns * 1e-9
        phases = [math.degrees(_wrap(f.phase_rad - ratio * psi)) for f in fits]
        trivial = all(f.amplitude < trivial_ue for f in fits)
        dphi = phase_difference_rad(fits[0], fits[1])
        info = seg.step
        rows.append(StepResponse(
            step=info.index, kind=info.kind, direction=info.direction, label=info.label,
            excitation_frequency_hz=seg.frequency_hz, excitation_amplitude_g=seg.amplitude_g,
            response_frequency_hz=f_r, window_start_s=start * 1e-9, window_end_s=min(end, int(t_ns[-1])) * 1e-9,
            samples=int(inside.sum()), right_amplitude_ue=fits[0].amplitude, left_amplitude_ue=fits[1].amplitude,
            right_phase_deg=phases[0], left_phase_deg=phases[1], phase_left_minus_right_deg=math.degrees(dphi),
            relation="trivial" if trivial else phase_relation(dphi)))
    return rows


def write_csv(path: str | pathlib.Path, rows: Sequence[StepResponse]) -> None:
    """One line per step, columns :data:`CSV_COLUMNS` (floats as repr: they read back exactly)."""
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for r in rows:
            writer.writerow([repr(v) if isinstance(v, float) else v for v in dataclasses.astuple(r)])


def plot_response_curves(path: str | pathlib.Path, rows: Sequence[StepResponse], title: str) -> None:
    """Amplitude of each tail against the swept quantity, up and down sweeps marked apart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    amplitude_sweep = bool(rows) and all(r.kind == "amplitude_sweep" for r in rows)
    x_name = "excitation_amplitude_g" if amplitude_sweep else "excitation_frequency_hz"
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True, constrained_layout=True)
    markers = {"up": ("^", "-"), "down": ("v", "--"), "": ("o", ":")}
    for ax, tail in zip(axes, ("right", "left")):
        for direction in ("up", "down", ""):
            sel = [r for r in rows if r.direction == direction]
            if not sel:
                continue
            marker, style = markers[direction]
            ax.plot([getattr(r, x_name) for r in sel], [getattr(r, f"{tail}_amplitude_ue") for r in sel],
                    marker=marker, linestyle=style, label=direction or "steady")
        ax.set_ylabel(f"{tail} tail amplitude (ue)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    axes[1].set_xlabel("excitation amplitude (g)" if amplitude_sweep else "excitation frequency (Hz)")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
