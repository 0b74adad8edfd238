"""A traced control-based-continuation branch against the model's full-ODE branch and an open-loop sweep.

* :func:`model_case` -- the :class:`~tail_analysis.periodic_orbits.ForcedCase` a continuation
  measures (same excitation, frequency, exciter drive, clamped tail, parameterising tail).
* :func:`compare` -- every measured point against the model's orbits (shooting on the ODE
  the plant integrates, ``periodic_orbits``):

  - **force error** at the measured amplitude: ``F / F_model(A) - 1``, where ``F_model(A)`` is
    the model orbit whose tail has the measured fundamental amplitude (well defined
    everywhere: the branch is a graph over A);
  - **amplitude error** at the measured force: ``A / A_model(F) - 1`` with ``A_model(F)`` the
    model orbit with the measured forcing on the same monotone piece of the branch (between
    the same folds). A point measured within its force error of a fold can lie beyond the
    fold's force, where that piece has no orbit; its ``A_model`` is then the fold's (the
    nearest point of the model curve) and ``beyond_fold`` is set. Choice: near a fold dA/dF
    is unbounded, so the amplitude error there says more about the fold's flatness than
    about the measurement; the force error is reported beside it everywhere;
  - the model's stability at the measured amplitude (Floquet multipliers).

* :func:`measured_folds` -- folds of the measured branch: the vertex of the parabola through
  the three points around each extremum of F(A).
* :func:`open_loop_amplitude_sweep` -- the up/down stepped-amplitude sweep of the same
  excitation on the simulated rig (``tail_model.simulation.simulate``, the lockstep rig the
  node graph reproduces bit for bit), summarised like the runner's sweeps
  (``sweep_summary``): the jumps a sweep makes at the folds.
* :func:`plot_s_curve` -- the picture: model branch (stable solid, unstable dashed, folds),
  the sweep's up and down points with their jumps, the continuation's points.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Sequence

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters, tail_index
from tail_excitation.programs import AmplitudeSweepStep, ExcitationProgram
from tail_model.rig import RigConfig
from tail_model.simulation import simulate

from .periodic_orbits import AmplitudeBranch, ForcedCase, orbit_at_amplitude
from .sweep_summary import StepResponse, step_responses

__all__ = ["PointComparison", "FoldComparison", "BranchComparison", "model_case", "compare", "measured_folds",
           "SweepPlan", "open_loop_amplitude_sweep", "plot_s_curve"]


@dataclasses.dataclass(frozen=True)
class PointComparison:
    """One measured point against the model (module docstring)."""

    amplitude_ue: float
    forcing_g: float
    model_forcing_g: float
    force_error: float
    model_amplitude_ue: float
    amplitude_error: float
    beyond_fold: bool
    model_stable: bool
    other_amplitude_ue: float
    model_other_amplitude_ue: float


@dataclasses.dataclass(frozen=True)
class FoldComparison:
    """A fold of the measured branch and the model's nearest fold."""

    amplitude_ue: float
    forcing_g: float
    model_amplitude_ue: float
    model_forcing_g: float

    @property
    def force_error(self) -> float:
        """Relative difference in F."""
        return self.forcing_g / self.model_forcing_g - 1.0

    @property
    def amplitude_error(self) -> float:
        """Relative difference in A."""
        return self.amplitude_ue / self.model_amplitude_ue - 1.0


@dataclasses.dataclass(frozen=True)
class BranchComparison:
    """Every point and fold of a measured branch against the model."""

    points: tuple[PointComparison, ...]
    folds: tuple[FoldComparison, ...]
    model: AmplitudeBranch

    def worst(self, field: str, unstable_only: bool = False) -> float:
        """Largest |field| over the points (the model-unstable ones only, if asked); NaN if none."""
        values = [abs(getattr(p, field)) for p in self.points if not (unstable_only and p.model_stable)]
        return max(values) if values else math.nan


def model_case(excitation: str, frequency_hz: float, exciter_gain: Sequence[float], tail: str,
               rig: RigConfig, steps_per_period: int = 256) -> ForcedCase:
    """The forced ODE a continuation of ``tail``'s amplitude measures on the rig ``rig``."""
    return ForcedCase(excitation, frequency_hz, tuple(exciter_gain) if excitation == "primary" else (1.0, 1.0),
                      clamped_tail=rig.clamped_tail, tail=tail, steps_per_period=steps_per_period)


def _pieces(branch: AmplitudeBranch) -> list[tuple[float, float]]:
    """Amplitude intervals between the folds (monotone pieces of F(A))."""
    a = branch.amplitude_ue[:, tail_index(branch.case.tail)]
    edges = [float(a.min())] + sorted(f.amplitude_ue[tail_index(branch.case.tail)] for f in branch.folds) + \
        [float(a.max())]
    return list(zip(edges[:-1], edges[1:]))


def compare(params: PlantParameters, branch: AmplitudeBranch, amplitudes_ue: Sequence[float],
            forcing_g: Sequence[float], other_amplitudes_ue: Sequence[float]) -> BranchComparison:
    """Compare measured points (amplitude of the branch's tail, forcing, the other tail's amplitude) with ``branch``.

    ``branch`` must span the measured amplitudes (a dense grid: the amplitude error
    interpolates F(A) between its orbits with a cubic spline).
    """
    case = branch.case
    i = tail_index(case.tail)
    grid = branch.amplitude_ue[:, i]
    order = np.argsort(grid)
    grid, force = grid[order], branch.forcing_g[order]
    if min(amplitudes_ue) < grid[0] or max(amplitudes_ue) > grid[-1]:
        raise ConfigError(f"the model branch spans {grid[0]:.1f} .. {grid[-1]:.1f} ue, the measured points "
                          f"{min(amplitudes_ue):.1f} .. {max(amplitudes_ue):.1f} ue; trace it wider")
    spline = CubicSpline(grid, force)
    orbits = [branch.orbits[j] for j in order]
    pieces = _pieces(branch)
    out = []
    for a, f, other in zip(amplitudes_ue, forcing_g, other_amplitudes_ue):
        nearest = orbits[int(np.argmin(np.abs(grid - a)))]
        orbit = orbit_at_amplitude(params, case, float(a), nearest)
        lo, hi = next((p for p in pieces if p[0] <= a <= p[1]), pieces[-1])
        f_lo, f_hi = float(spline(lo)), float(spline(hi))
        if (f_lo - f) * (f_hi - f) <= 0.0:
            a_model = brentq(lambda x: float(spline(x)) - f, lo, hi, xtol=1e-9)
            beyond = False
        else:
            a_model = lo if abs(f_lo - f) < abs(f_hi - f) else hi
            beyond = True
        out.append(PointComparison(
            amplitude_ue=float(a), forcing_g=float(f), model_forcing_g=orbit.forcing_g,
            force_error=float(f) / orbit.forcing_g - 1.0, model_amplitude_ue=float(a_model),
            amplitude_error=float(a) / float(a_model) - 1.0, beyond_fold=beyond, model_stable=orbit.stable,
            other_amplitude_ue=float(other), model_other_amplitude_ue=orbit.amplitude_ue[1 - i]))
    folds = []
    for a_fold, f_fold in measured_folds(amplitudes_ue, forcing_g):
        if branch.folds:
            model = min(branch.folds, key=lambda o: abs(o.amplitude_ue[i] - a_fold))
            folds.append(FoldComparison(a_fold, f_fold, model.amplitude_ue[i], model.forcing_g))
    return BranchComparison(tuple(out), tuple(folds), branch)


def measured_folds(amplitudes_ue: Sequence[float], forcing_g: Sequence[float]) -> list[tuple[float, float]]:
    """(A, F) of each fold of a measured branch: the vertex of a parabola through an extremum of F.

    The parabola goes through the extremum and its two neighbours.
    """
    a = np.asarray(amplitudes_ue, dtype=float)
    f = np.asarray(forcing_g, dtype=float)
    order = np.argsort(a)
    a, f = a[order], f[order]
    folds = []
    for j in range(1, len(a) - 1):
        if (f[j] - f[j - 1]) * (f[j + 1] - f[j]) < 0.0:
            c2, c1, c0 = np.polyfit(a[j - 1:j + 2], f[j - 1:j + 2], 2)
            vertex = -c1 / (2.0 * c2)
            folds.append((float(vertex), float(c0 + c1 * vertex + c2 * vertex * vertex)))
    return folds


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """An up/down stepped-amplitude sweep of the open-loop rig at the continuation's frequency."""

    start_g: float
    stop_g: float
    step_g: float
    settle_s: float = 40.0
    measure_s: float = 4.0


def open_loop_amplitude_sweep(params: PlantParameters, rig: RigConfig, excitation: str, frequency_hz: float,
                              exciter_gain: Sequence[float], plan: SweepPlan) -> list[StepResponse]:
    """The sweep up then down with the controllers off, on the simulated rig; one row per measured step."""
    step = AmplitudeSweepStep(frequency_hz=frequency_hz, start_g=plan.start_g, stop_g=plan.stop_g,
                              step_g=plan.step_g, settle_s=plan.settle_s, measure_s=plan.measure_s,
                              direction="up_down")
    output = "exciter" if excitation == "primary" else "shaker"
    program = ExcitationProgram(output=output, tail_gain=tuple(exciter_gain) if output == "exciter" else (1.0, 1.0),
                                steps=(step,))
    result = simulate(params, rig, program, program.duration_s)
    if result.fault is not None:
        raise ConfigError(f"the open-loop sweep left the model's validity: {result.fault}")
    return step_responses(result.t_s, result.strain_ue, tuple(program.segments()),
                          ratio=1.0 if output == "exciter" else 0.5)


def plot_s_curve(path: str | pathlib.Path, comparison: BranchComparison, *, sweep: Sequence[StepResponse] = (),
                 unaccepted: Sequence[tuple[float, float, str]] = (), title: str = "") -> pathlib.Path:
    """Draw the model branch, the sweep and the measured points (module docstring) to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    branch = comparison.model
    i = tail_index(branch.case.tail)
    a, f, stable = branch.amplitude_ue[:, i], branch.forcing_g, branch.stable
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    edges = np.flatnonzero(np.diff(stable.astype(int))) + 1
    label = {True: "model (full ODE), stable", False: "model (full ODE), unstable"}
    for lo, hi in zip(np.r_[0, edges], np.r_[edges, len(a)]):
        seg = slice(max(lo - 1, 0), hi)
        ax.plot(f[seg], a[seg], color="0.25", linestyle="-" if stable[lo] else "--", linewidth=1.4,
                label=label.pop(bool(stable[lo]), None))
    for fold in branch.folds:
        ax.plot(fold.forcing_g, fold.amplitude_ue[i], "o", color="0.25", markersize=5)
    for direction, marker, color in (("up", "^", "tab:blue"), ("down", "v", "tab:orange")):
        rows = [r for r in sweep if r.direction == direction]
        if rows:
            ax.plot([r.excitation_amplitude_g for r in rows],
                    [(r.right_amplitude_ue, r.left_amplitude_ue)[i] for r in rows], marker=marker, color=color,
                    linestyle=":", linewidth=0.8, markersize=5, label=f"sweep {direction} (open loop)")
    points = comparison.points
    ax.plot([p.forcing_g for p in points], [p.amplitude_ue for p in points], "o", markerfacecolor="none",
            markeredgecolor="tab:red", markersize=7, markeredgewidth=1.3, label="control-based continuation")
    for f_u, a_u, status in unaccepted:
        ax.plot(f_u, a_u, "x", color="tab:red", markersize=8)
        ax.annotate(status, (f_u, a_u), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("excitation amplitude F (g)")
    ax.set_ylabel(f"{TAILS[i]} tail amplitude (ue, fundamental)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    path = pathlib.Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
