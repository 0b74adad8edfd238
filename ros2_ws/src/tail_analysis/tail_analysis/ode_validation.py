"""Full-ODE continuation against long-time integration of the same ODE: amplitudes and stability.

For a full-ODE diagram (:func:`~tail_analysis.ode_continuation.trace_ode_diagram`),
:func:`check_points` picks ``per_stable_run`` points on every stable run of every branch -- the two ends of
the run (the stable point nearest each bifurcation, found by bisection between the continuation's points, at
which the response still settles within the integration time: its slowest Floquet exponent is at least
``min_rate_per_s``, and at least ``min_distance`` from the bifurcation) and ones evenly spaced in arclength
between, interpolated between continuation points and solved by Newton, so a short run gets as many as a long
one -- and the most unstable point of every unstable run (where the fastest exponent is at least
``min_rate_per_s``).
:func:`integrate_points` starts the batch RK4 engine (``tail_model.integrator.integrate``) on each
periodic solution with a seeded relative perturbation, integrates long enough for the perturbation to
decay (or grow) by ``decades`` decades at the point's own Floquet rate (capped), and compares the
oscillation amplitude (sqrt 2 x rms over the last whole periods) with the harmonic balance's, and
measures the perturbation at the end: against an unperturbed run from the same solution (stable points:
free of the truncation and phase errors) or against the periodic solution at the final instant (unstable
points; the forced response has a fixed phase). A stable point must be within ``tolerance`` in amplitude
with its perturbation decayed tenfold, an unstable one must have grown it (or escaped). The perturbation is
small (0.2 %) because the stable responses near the well edge have thin basins: 1 % sends some of them out
of the well. The integration is the batch RK4 of the same ODE with the same continuous-time laws
(``closed_loop.CaseBatch``), independent of the harmonic balance.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tail_common.config import param, validate
from tail_common.errors import ConvergenceError
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients, escape_limits_ue

from .closed_loop import CaseBatch
from .continuation import Diagram
from .equilibria import newton


__all__ = ["ValidationSettings", "CheckPoint", "check_points", "integrate_points"]


@dataclasses.dataclass(frozen=True)
class ValidationSettings:
    """Point selection and integration of the validation."""

    per_stable_run: int = param(5, description="points per stable run of a branch (both ends included)", ge=2)
    per_unstable_run: int = param(1, description="points per unstable run", ge=0)
    min_rate_per_s: float = param(0.03, description="slowest |Floquet exponent| accepted at a checked point",
                                  unit="1/s", gt=0.0)
    min_amplitude_ue: float = param(1.0, description="smallest tail amplitude checked", unit="ue", gt=0.0)
    perturbation: float = param(0.002, description="relative perturbation of the initial state (per oscillator, of "
                                                   "its peak and peak velocity)", gt=0.0)
    min_distance: float = param(0.001, description="closest a checked point comes to a bifurcation (parameter units): "
                                                   "nearer a fold the perturbation could cross to another basin",
                                ge=0.0)
    decades: float = param(2.0, description="decades of decay (growth) integrated at the point's rate", gt=0.0)
    max_duration_s: float = param(300.0, description="longest integration", unit="s", gt=0.0)
    min_duration_s: float = param(20.0, description="shortest integration", unit="s", gt=0.0)
    tolerance: float = param(0.005, description="largest relative amplitude difference of a stable point", gt=0.0)
    step_s: float = param(0.0005, description="RK4 step of the integration: its phase error over the longest runs "
                                              "stays under a hundredth of the perturbation", unit="s", gt=0.0)
    seed: int = param(0, description="seed of the perturbations", ge=0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass
class CheckPoint:
    """One checked periodic response and what the integration made of it."""

    branch: int
    parameter: float
    x: np.ndarray                     # harmonic-balance solution at ``parameter``
    amplitudes_ue: np.ndarray         # its response-harmonic amplitudes (tails, absorbers)
    stable: bool                      # Floquet
    rate_per_s: float                 # slowest decay rate (stable) or fastest growth rate (unstable)
    distance_to_bifurcation: float    # parameter distance to the nearest bifurcation of the diagram
    run: int = 0                      # the run of its branch it was picked on: index of the run's first point
    duration_s: float = 0.0
    simulated_ue: np.ndarray | None = None
    relative_difference: float = math.nan   # largest over the tails of |a_sim - a_hb| / a_hb (tails >= 5 % of
    #                                         the larger)
    escaped: bool = False
    decay_ratio: float = math.nan           # final perturbation / initial (scaled state)
    agrees: bool | None = None              # stable: amplitude within tolerance and decay_ratio < 0.1;
    #                                         unstable: decay_ratio > 1 or escaped


def _runs(flags: np.ndarray) -> list:
    edges = np.flatnonzero(np.diff(flags.astype(int))) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [len(flags)]])
    return [(int(a), int(b)) for a, b in zip(starts, stops)]


def _solved(diagram: Diagram, value: float, x0: np.ndarray):
    """The periodic solution at ``value`` from ``x0``: (x, real parts of its Floquet exponents, amplitudes) or None."""
    s = diagram.system.at(diagram.parameter_name, value)
    try:
        x = newton(s.rhs, s.jacobian, x0, tol=1e-12, scale=max(1.0, np.abs(x0).max()))
    except ConvergenceError:
        return None
    exps = s.stability_eigenvalues(x).real
    return (x, exps, s.amplitudes(x)) if np.isfinite(exps).all() else None


def _distance(bifurcations: np.ndarray, value: float) -> float:
    return float(np.abs(bifurcations - value).min()) if bifurcations.size else math.inf


def _acceptable(solved, value: float, stable: bool, settings: ValidationSettings, n_t: int,
                bifurcations: np.ndarray) -> bool:
    """A solved point of the stability asked for, above the amplitude and rate limits, not too near a bifurcation."""
    if solved is None:
        return False
    _, exps, amps = solved
    return bool((exps < 0).all() == stable and amps[:n_t].max() >= settings.min_amplitude_ue
                and abs(exps.max()) >= settings.min_rate_per_s
                and _distance(bifurcations, value) >= settings.min_distance)


def _run_end(diagram: Diagram, b, inside: int, outside: int, settings: ValidationSettings, n_t: int,
             bifurcations: np.ndarray, steps: int = 6) -> tuple:
    """The acceptable stable point nearest the bifurcation between rows ``inside`` (acceptable) and ``outside``.

    Bisection on the segment between the two continuation points (``steps`` halvings, each a Newton solve at the
    interpolated parameter from the interpolated state), so that a run's end is as near its bifurcation as the
    rate and amplitude limits allow, not only as near as the continuation's last point before it. Returns
    (parameter, state, amplitudes).
    """
    best = (float(b.parameter[inside]), b.x[inside], b.amplitudes_ue[inside])
    good, bad = 0.0, 1.0
    for _ in range(steps):
        t = 0.5 * (good + bad)
        value = float((1.0 - t) * b.parameter[inside] + t * b.parameter[outside])
        solved = _solved(diagram, value, (1.0 - t) * b.x[inside] + t * b.x[outside])
        if _acceptable(solved, value, True, settings, n_t, bifurcations):
            good, best = t, (value, solved[0], solved[2])
        else:
            bad = t
    return best


def _run_points(diagram: Diagram, b, rows: np.ndarray, count: int, settings: ValidationSettings, n_t: int,
                bifurcations: np.ndarray) -> list:
    """``count`` (parameter, start state) pairs along the acceptable rows of one stable run, evenly in arclength.

    The two ends are moved towards the run's bifurcations (:func:`_run_end`); between them the points are evenly
    spaced in the arclength of (parameter / range, tail amplitudes / 100 ue) along the path through the ends and
    the continuation points, each interpolated linearly between its two bracketing nodes (a Newton start) -- so a
    short run with fewer continuation points than ``count`` still gets ``count`` points.
    """
    first, last = int(rows[0]), int(rows[-1])
    nodes = [(float(b.parameter[k]), b.x[k], b.amplitudes_ue[k]) for k in range(first, last + 1)]
    if first > 0:
        nodes.insert(0, _run_end(diagram, b, first, first - 1, settings, n_t, bifurcations))
    if last + 1 < len(b.parameter):
        nodes.append(_run_end(diagram, b, last, last + 1, settings, n_t, bifurcations))
    span = diagram.parameter_range[1] - diagram.parameter_range[0]
    coords = np.array([np.concatenate([[value / span], amps[:n_t] / 100.0]) for value, _, amps in nodes])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(coords, axis=0), axis=1))])
    if arc[-1] == 0.0:
        return [nodes[0][:2]]
    out = []
    for target in np.linspace(0.0, arc[-1], count):
        j = int(np.clip(np.searchsorted(arc, target, side="right") - 1, 0, len(nodes) - 2))
        t = float(np.clip((target - arc[j]) / (arc[j + 1] - arc[j]), 0.0, 1.0)) if arc[j + 1] > arc[j] else 0.0
        (v0, x0, _), (v1, x1, _) = nodes[j], nodes[j + 1]
        out.append(((1.0 - t) * v0 + t * v1, (1.0 - t) * x0 + t * x1))
    return out


def check_points(diagram: Diagram, settings: ValidationSettings = ValidationSettings()) -> list:
    """Points to integrate on every stable (and unstable) run of every branch (module docstring).

    Every stable run with an acceptable continuation point gets ``per_stable_run`` points (:func:`_run_points`),
    whatever its number of continuation points; a point whose Newton solve fails or lands outside the limits
    (stability, amplitude, rate, ``min_distance``) is dropped.
    """
    n_t = len(diagram.system.tails)
    bifurcations = np.array([sp.parameter for sp in diagram.bifurcations()] + [
        tb.parameter for tb in diagram.trivial_boundaries])
    out = []
    for b in diagram.branches:
        amp = b.amplitudes_ue[:, :n_t].max(axis=1)
        rate = b.eigenvalues.real.max(axis=1)
        for lo, hi in _runs(b.stable):
            stable = bool(b.stable[lo])
            rows = np.arange(lo, hi)
            ok = rows[(amp[rows] >= settings.min_amplitude_ue) & (np.abs(rate[rows]) >= settings.min_rate_per_s)
                      & (np.abs(b.parameter[rows, None] - bifurcations[None, :]).min(axis=1, initial=math.inf)
                         >= settings.min_distance)]
            count = settings.per_stable_run if stable else settings.per_unstable_run
            if ok.size == 0 or count == 0:
                continue
            if stable:
                starts = _run_points(diagram, b, ok, count, settings, n_t, bifurcations)
            else:
                k = int(ok[np.argmax(rate[ok])])
                starts = [(float(b.parameter[k]), b.x[k])]
            for value, x0 in starts:
                solved = _solved(diagram, value, x0)
                if _acceptable(solved, value, stable, settings, n_t, bifurcations):
                    x, exps, amps = solved
                    out.append(CheckPoint(b.id, value, x, amps, stable, float(abs(exps.max())),
                                          _distance(bifurcations, value), lo))
    return out


def _simulate(plant, cases: list, states: np.ndarray, duration_s: float, window_s: float, step_s: float,
              periods_s: np.ndarray):
    """Batch RK4 of the full ODE with the continuous-time laws.

    Per trajectory the oscillation amplitude sqrt(2) x rms(u - mean) over the last whole number of base
    periods within ``window_s``, and escapes.
    """
    batch = CaseBatch(plant, cases)
    rows = 8 if batch.has_absorbers else 4
    coefficients = ModelCoefficients.from_parameters(plant)
    n_steps = int(round(duration_s / step_s))
    n_window = int(round(window_s / step_s))
    quiet = n_steps - n_window
    limits = escape_limits_ue(plant, 1.25)
    state = tuple(states.T[:rows].copy())
    kw = dict(escape_limits_ue=limits, feedback=batch.feedback)
    first = integrate(coefficients, state, 0.0, quiet * step_s, step_s, batch.forcing, record_every=quiet, **kw)
    last = integrate(coefficients, tuple(np.asarray(first.final_state)), quiet * step_s, n_window * step_s, step_s,
                     batch.forcing, record_every=1, **kw)
    t = last.t_s
    oscillators = [0, 2, 4, 5][: (4 if batch.has_absorbers else 2)]
    amps = np.zeros((len(cases), len(oscillators)))
    for j in range(len(cases)):
        whole = int(np.floor((t[-1] - t[0]) / periods_s[j])) * periods_s[j]
        sel = t >= t[-1] - whole
        u = last.state[sel][:, oscillators, j]
        amps[j] = math.sqrt(2.0) * np.std(u, axis=0)
    final = np.zeros((len(cases), 8))
    final[:, :rows] = np.asarray(last.final_state).T
    return amps, np.asarray(first.escaped) | np.asarray(last.escaped), final, float(t[-1])


def integrate_points(diagram: Diagram, points: list, settings: ValidationSettings = ValidationSettings()) -> list:
    """Integrate every point in one batch and fill in the comparison (module docstring).

    Each point needs ``decades`` decades at its own rate (clipped to the duration limits); the batch runs
    for the longest of them (the engine's cost is per step, nearly independent of the batch size). The
    perturbation is relative per oscillator: ``perturbation`` x its peak on the displacement and x its
    peak velocity on the velocity. Amplitudes on both sides are sqrt(2) x rms of the oscillating part
    (the harmonic balance's :meth:`~tail_analysis.harmonic_balance.HarmonicBalanceSystem.amplitudes`),
    whatever harmonic the response is at.
    """
    hb = diagram.system
    n_t = len(hb.tails)
    if not points:
        return points
    rng = np.random.default_rng(settings.seed)
    duration = max(float(np.clip(settings.decades * math.log(10.0) / p.rate_per_s, settings.min_duration_s,
                                 settings.max_duration_s)) for p in points)
    duration = settings.step_s * round(duration / settings.step_s)
    cases, states, unperturbed, periods, scales, initial = [], [], [], [], [], []
    for p in points:
        s = hb.at(diagram.parameter_name, p.parameter)
        state = s.ode_state(p.x)
        u, v = s.time_series(p.x, np.linspace(0.0, s.period_s, 64, endpoint=False))
        scale = np.zeros(8)
        for o, tail in enumerate(s.tails):
            scale[2 * tail], scale[2 * tail + 1] = np.abs(u[o]).max(), np.abs(v[o]).max()
            if s.case.has_absorbers:
                f = n_t + o
                scale[4 + tail], scale[6 + tail] = np.abs(u[f]).max(), np.abs(v[f]).max()
        # An oscillator at rest (a saturation filter on its semi-trivial branch) is perturbed by 0.1 ue: its
        # instability is the one to be seen. Clamped tails and absent absorbers are not perturbed.
        present = np.zeros(8, dtype=bool)
        for tail in s.tails:
            present[[2 * tail, 2 * tail + 1]] = True
            if s.case.has_absorbers:
                present[[4 + tail, 6 + tail]] = True
        velocity = np.array([False, True, False, True, False, False, True, True])
        rest = present & (scale == 0.0)
        scale[rest] = np.where(velocity[rest], 0.1 * s.omega, 0.1)
        delta = np.where(rest, 1.0, settings.perturbation) * scale * rng.standard_normal(8) * present
        scale = np.where(scale > 0.0, scale, 1.0)
        states.append(state + delta)
        unperturbed.append(state)
        scales.append(scale)
        initial.append(np.linalg.norm(delta / scale))
        cases.append(s.case)
        periods.append(s.period_s)
    # Each point twice, perturbed and not: the perturbation's decay is measured between the two, free of the
    # truncation error of the harmonic balance and of the integrator's phase error.
    n = len(points)
    amps, escaped, final, t_end = _simulate(hb.plant, cases * 2, np.array(states + unperturbed), duration, 4.0,
                                            settings.step_s, np.array(periods * 2))
    for j, p in enumerate(points):
        s = hb.at(diagram.parameter_name, p.parameter)
        p.duration_s = duration
        p.simulated_ue = amps[j]
        p.escaped = bool(escaped[j])
        ref = p.amplitudes_ue[:n_t]
        counted = ref >= 0.05 * ref.max()
        p.relative_difference = float(np.max(np.abs(amps[j, :n_t] - ref)[counted] / ref[counted]))
        if p.stable:
            # Against the unperturbed run (or a symmetric image of it, the same response shifted or mirrored:
            # near a symmetry-breaking pitchfork the perturbation can carry it to the image).
            reference = [final[n + j]] + [s.ode_state(img, t_end) - s.ode_state(p.x, t_end) + final[n + j]
                                          for img in s.symmetric_images(p.x)]
        else:
            # The unperturbed run leaves an unstable response too (from the truncation error): against the
            # periodic solution itself, at the final instant (the forced response has a fixed phase).
            reference = [s.ode_state(p.x, t_end)]
        p.decay_ratio = math.inf if p.escaped else min(
            float(np.linalg.norm((final[j] - r) / scales[j]) / initial[j]) for r in reference)
        p.agrees = bool(p.relative_difference <= settings.tolerance and p.decay_ratio < 0.1) if p.stable else \
            bool(p.escaped or p.decay_ratio > 1.0)
    return points
