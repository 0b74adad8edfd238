"""Response curves of the full ODE: continuation of its periodic responses, and the comparison with first order.

:func:`trace_ode_diagram` traces every branch of periodic responses of the plant ODE
(:class:`~tail_analysis.harmonic_balance.HarmonicBalanceSystem`, Floquet stability) with
the same pseudo-arclength continuation, bifurcation detection and branch switching as the
modulation equations (:func:`~tail_analysis.continuation.trace_diagram`). Seeds: the
trivial solution (parametric) or the small response at the range's start (primary), every branch
point's emanating branches, and -- instead of random multi-start Newton in the much larger
harmonic space -- the first-order diagram's branches (each first-order state, put on its
response harmonic, is a Newton start of the ODE's periodic response), so that branches not
connected to the trivial solution are found where the theory has them.

Choices (the issue is silent):

* A branch ends where a tail's peak excursion reaches ``escape_factor`` x its well edge, 1.0 by
  default for the ODE: a periodic response whose peak reaches the edge of the static potential
  well passes its saddle, where the softening cubic fitted below it has left its validity and the
  orbit approaches the separatrix (its period grows without bound and no truncated Fourier series
  converges). The first-order diagram keeps 1.25 x on its amplitude (the modulation equations'
  amplitude is the peak only to first order).
* The trivial solution's instability boundaries are complete (:func:`trivial_instability_boundaries`):
  its branch points are the real eigenvalues of a matrix polynomial (exact within the
  truncation, however narrow the tongue), and where a complex pair of Floquet multipliers leaves
  the unit circle (combination resonances, e.g. near (W_1 + W_2) / n -- no branch point there) a
  scan of the trivial solution's monodromy matrix on a grid of ``scan_step_hz`` finds the
  interval, refined by Brent's method on the largest |mu| - 1; such points are added to the
  trivial branch as ``hopf`` (Neimark-Sacker) points. Intervals narrower than the scan step can
  be missed; the step is stated with the result.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
from scipy.optimize import brentq

from tail_common.config import param, validate
from tail_common.errors import ConvergenceError
from tail_common.parameters import PlantParameters

from .continuation import ContinuationSettings, Diagram, SpecialPoint, _crossings, trace_diagram
from .equilibria import newton
from .floquet import monodromy
from .harmonic_balance import HarmonicBalanceSettings, HarmonicBalanceSystem
from .modulation import CaseConfig


__all__ = ["OdeSettings", "TrivialBoundary", "BranchDiscrepancy", "trace_ode_diagram",
           "trivial_instability_boundaries", "theory_discrepancy", "ode_continuation_settings"]


@dataclasses.dataclass(frozen=True)
class OdeSettings:
    """What the full-ODE diagram adds to the continuation settings."""

    escape_factor: float = param(1.0, description="a branch ends where a tail's peak passes this multiple of its "
                                                  "well edge", ge=1.0)
    scan_step_hz: float = param(0.005, description="grid of the trivial solution's Floquet scan (complex-pair "
                                                   "instability intervals narrower than this can be missed)",
                                unit="Hz", gt=0.0)
    seeds_per_branch: int = param(3, description="first-order states per theory branch used as Newton starts",
                                  ge=0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class TrivialBoundary:
    """Where the trivial solution of the ODE gains or loses an unstable Floquet multiplier.

    ``kind``: ``branch_point`` (a real multiplier through +1 over the base period, i.e. -1 over the
    excitation period: a subharmonic tongue's edge), ``period_doubling`` (through -1) or
    ``neimark_sacker`` (a complex pair); ``unstable_above``: the side with the extra unstable multiplier.
    """

    parameter: float
    kind: str
    multiplier: complex
    unstable_above: bool


@dataclasses.dataclass(frozen=True)
class BranchDiscrepancy:
    """First order against the full ODE along one first-order branch.

    Every compared point of the theory branch is compared with the ODE's periodic response nearest to it
    at the same parameter value (:func:`theory_discrepancy`); the difference is the largest tail-amplitude
    difference relative to the largest tail amplitude of the two (so that a tail near an antiresonance, or
    at rest beside a dominant one, does not make a meaningless ratio; 100 % where the ODE's nearest
    response is the trivial one, e.g. between the two models' pitchforks).
    """

    branch: int
    points: int                   # compared points of the theory branch
    matched: int                  # of which the ODE has a response at the same parameter value
    max_relative: float           # largest over the matched points
    max_relative_stable: float    # largest over matched points where the theory is stable (nan if none)
    at_parameter: float           # where the largest difference is
    stable_matched: int
    at_parameter_stable: float = math.nan   # where the largest difference on the stable part is
    max_relative_stable_large: float = math.nan  # on stable points at >= 20 % of the branch's largest amplitude
    #: stable theory points whose nearest ODE response is unstable (Floquet): there the first-order
    #: response has no stable counterpart in the ODE, and the difference is to another kind of solution
    stable_without_stable_counterpart: int = 0


def ode_continuation_settings(settings: ContinuationSettings, ode: OdeSettings) -> ContinuationSettings:
    """The continuation settings for the harmonic balance: no random multi-start, the ODE's escape rule."""
    return dataclasses.replace(settings, newton_seed_values=0, escape_factor=ode.escape_factor)


def _theory_seeds(system: HarmonicBalanceSystem, theory: Diagram, count: int) -> list:
    seeds = []
    for b in theory.branches:
        if len(b.parameter) < 2 or count == 0:
            continue
        rows = np.flatnonzero(b.amplitudes_ue[:, : len(system.tails)].max(axis=1) > 1.0)
        if rows.size == 0:
            continue
        # Stable points first (the ones a simulation sees), then spread along the branch.
        stable = rows[b.stable[rows]]
        picks = (list(stable[np.linspace(0, stable.size - 1, min(count, stable.size)).astype(int)])
                 if stable.size else [])
        picks += list(rows[np.linspace(0, rows.size - 1, count).astype(int)])
        for k in dict.fromkeys(int(v) for v in picks):
            seeds.append((float(b.parameter[k]), system.from_modulation(b.x[k])))
    return seeds


def trace_ode_diagram(plant: PlantParameters, case: CaseConfig, parameter: str, parameter_range: tuple[float, float],
                      settings: ContinuationSettings = ContinuationSettings(),
                      harmonic_balance: HarmonicBalanceSettings = HarmonicBalanceSettings(),
                      ode: OdeSettings = OdeSettings(), theory: Diagram | None = None,
                      seeds: Sequence = ()) -> Diagram:
    """Every branch of periodic responses of the full ODE over ``parameter_range`` (module docstring).

    Parameters
    ----------
    plant, case : the model and the case (its value of ``parameter`` is ignored)
    parameter, parameter_range : as for :func:`~tail_analysis.continuation.trace_diagram`
    settings : continuation settings (random multi-start is switched off; ``ode.escape_factor`` replaces
        the escape rule)
    harmonic_balance : truncation and sampling
    ode : :class:`OdeSettings`
    theory : the first-order diagram of the same case and range, whose branches seed this one
    seeds : further starts ``(parameter value, x)`` in the harmonic-balance layout

    Returns
    -------
    Diagram whose ``system`` is the :class:`~tail_analysis.harmonic_balance.HarmonicBalanceSystem`;
    eigenvalues are Floquet exponents (1/s). For a case with a trivial solution the diagram also carries
    ``trivial_boundaries`` (list of :class:`TrivialBoundary`) and ``scan_step_hz``.
    """
    system = HarmonicBalanceSystem(plant, case, harmonic_balance)
    starts = list(seeds) + (_theory_seeds(system, theory, ode.seeds_per_branch) if theory is not None else [])
    diagram = trace_diagram(system, parameter, parameter_range, ode_continuation_settings(settings, ode), seeds=starts)
    zero = np.zeros(system.dimension)
    if np.abs(system.rhs(zero)).max() == 0.0 and parameter == "frequency_hz":
        diagram.trivial_boundaries = trivial_instability_boundaries(system, parameter_range, ode.scan_step_hz)
        diagram.scan_step_hz = ode.scan_step_hz
        trivial = diagram.branches[0]
        located = [sp.parameter for sp in trivial.special if sp.kind in ("branch_point", "hopf")]
        for tb in diagram.trivial_boundaries:
            if tb.kind != "branch_point" and not any(abs(tb.parameter - v) < 1e-6 for v in located):
                increasing = trivial.parameter[-1] > trivial.parameter[0]
                k = int(np.searchsorted(trivial.parameter, tb.parameter)) if increasing else 0
                trivial.special.append(SpecialPoint("hopf", tb.parameter, zero.copy(), np.zeros(system.n_oscillators),
                                                    trivial.id, k))
        trivial.special.sort(key=lambda sp: sp.index)
    return diagram


def _largest_log_multiplier(system: HarmonicBalanceSystem, frequencies_hz: np.ndarray) -> np.ndarray:
    """max log|mu| over the base period of the trivial solution at every frequency (batched monodromy matrices).

    The trivial solution's variational equations have the excitation period, half the base period (rho = 2):
    the monodromy matrix over the base period is the square of the one over its first half.
    """
    half = system.settings.floquet_steps // 2
    out = []
    for start in range(0, len(frequencies_hz), 512):
        a = system.trivial_variational_matrices(frequencies_hz[start:start + 512])[:, :half]
        mu = np.linalg.eigvals(monodromy(a, math.pi))
        out.append(2.0 * np.log(np.abs(mu)).max(axis=1))
    return np.concatenate(out)


def trivial_instability_boundaries(system: HarmonicBalanceSystem, frequency_range_hz: tuple[float, float],
                                   scan_step_hz: float = 0.005) -> list:
    """Every frequency in the range where the trivial solution's largest |Floquet multiplier| passes 1.

    A scan on a grid of ``scan_step_hz`` (batched monodromy matrices), each sign change of
    max log|mu| refined by Brent's method to 1e-10 Hz and classified by the crossing multiplier's
    argument (module docstring). Branch points, which the continuation locates itself, come out
    here too (an independent check of them).
    """
    lo, hi = (float(v) for v in frequency_range_hz)
    n = max(2, int(math.ceil((hi - lo) / scan_step_hz)) + 1)
    grid = np.linspace(lo, hi, n)
    zero = np.zeros(system.dimension)
    g = _largest_log_multiplier(system, grid)

    # Refinement with four times the Magnus steps (the multipliers' error falls as steps^-4).
    fine = HarmonicBalanceSystem(system.plant, system.case, dataclasses.replace(
        system.settings, floquet_steps=4 * system.settings.floquet_steps))

    def growth(f: float) -> float:
        s = fine.at("frequency_hz", f, checked=False)
        return float(np.log(np.abs(np.linalg.eigvals(s.monodromy(zero)))).max())

    out = []
    for k in np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0):
        if np.sign(growth(grid[k])) == np.sign(growth(grid[k + 1])):
            continue  # a sign change of the coarse scan only
        f = brentq(growth, grid[k], grid[k + 1], xtol=1e-10, rtol=4 * np.finfo(float).eps)
        mu = np.linalg.eigvals(fine.at("frequency_hz", f, checked=False).monodromy(zero))
        crossing = complex(mu[np.argmin(np.abs(np.abs(mu) - 1.0))])
        angle = abs(math.atan2(crossing.imag, crossing.real))
        kind = "branch_point" if angle < 1e-3 else ("period_doubling" if angle > math.pi - 1e-3 else "neimark_sacker")
        out.append(TrivialBoundary(float(f), kind, crossing, bool(g[k + 1] > 0)))
    return out


def theory_discrepancy(theory: Diagram, ode: Diagram, max_points_per_branch: int = 60) -> list:
    """:class:`BranchDiscrepancy` of every first-order branch against the ODE's periodic responses.

    Up to ``max_points_per_branch`` points of each theory branch (evenly along it, amplitudes above 1 ue) are
    compared with the ODE's response *nearest* in tail amplitudes among all its responses at the same parameter
    value (every branch of the ODE diagram crossing it, the trivial one included; the chosen state corrected by
    Newton at that value). Where the ODE's nearest response is the trivial one the difference is 100 %. At a
    stable theory point the matched ODE response's Floquet stability is computed too: where it is unstable, the
    first-order response has no stable counterpart there (counted in ``stable_without_stable_counterpart``).
    """
    hb = ode.system
    name = ode.parameter_name
    n_t = len(hb.tails)
    out = []
    for b in theory.branches:
        rows = np.flatnonzero(b.amplitudes_ue[:, :n_t].max(axis=1) > 1.0)
        if rows.size == 0:
            continue
        rows = rows[np.unique(np.linspace(0, rows.size - 1, min(rows.size, max_points_per_branch)).astype(int))]
        rel, rel_stable, where, where_stable, large, matched, stable_matched = [], [], [], [], [], 0, 0
        without = 0
        peak = float(b.amplitudes_ue[:, :n_t].max())
        for k in rows:
            value = float(b.parameter[k])
            a_th = b.amplitudes_ue[k, :n_t]
            s = hb.at(name, value, checked=False)
            states = [x for ob in ode.branches for x in _crossings(ob, value)]
            if not states:
                continue
            amps = np.array([s.amplitudes(x)[:n_t] for x in states])
            x = states[int(np.argmin(np.abs(amps - a_th).max(axis=1)))]
            try:
                x = newton(s.rhs, s.jacobian, x, tol=1e-11, scale=max(1.0, np.abs(x).max()), max_iter=20)
            except ConvergenceError:
                pass  # the interpolated state is within the branch's step of the solution
            a_ode = s.amplitudes(x)[:n_t]
            d = float(np.max(np.abs(a_th - a_ode)) / max(float(a_ode.max()), float(a_th.max()), 1e-9))
            matched += 1
            rel.append(d)
            where.append(value)
            if b.stable[k]:
                stable_matched += 1
                exps = s.stability_eigenvalues(x).real
                without += int(not (np.isfinite(exps).all() and (exps < 0).all()))
                rel_stable.append(d)
                where_stable.append(value)
                if a_th.max() >= 0.2 * peak:
                    large.append(d)
        if matched:
            i = int(np.argmax(rel))
            j = int(np.argmax(rel_stable)) if rel_stable else None
            out.append(BranchDiscrepancy(b.id, int(rows.size), matched, rel[i],
                                         rel_stable[j] if j is not None else math.nan, where[i], stable_matched,
                                         where_stable[j] if j is not None else math.nan,
                                         max(large) if large else math.nan, without))
        else:
            out.append(BranchDiscrepancy(b.id, int(rows.size), 0, math.nan, math.nan, math.nan, 0))
    return out
