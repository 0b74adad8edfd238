"""Pseudo-arclength continuation of modulation-equation equilibria, with bifurcation detection (appendix A.3).

Curves ``f(x; lambda) = 0`` are traced in a scaled space ``y = (x / x_s, lambda / lambda_s)``
(``x_s`` an amplitude scale in ue, ``lambda_s`` the width of the parameter range), so that
one step length means the same thing for amplitudes and for the parameter:

* **predictor**: the unit tangent ``t`` solves ``[f_y; t_prev^T] t = e_{n+1}`` (``f_y`` is the
  analytic ``[f_x x_s, f_lambda lambda_s]``); its orientation follows the previous tangent
  (direction control), so a branch turns around folds without reversing;
* **corrector**: Newton on ``f(y) = 0`` and ``t^T (y - y_pred) = 0`` (the pseudo-arclength
  hyperplane through the prediction);
* **adaptive step**: grows by 1.3 after a corrector that needed at most 3 iterations, halves
  after a failure or when consecutive tangents turn by more than ``max_turn_rad``, down to
  ``step_min`` (then the branch ends, reported as such); a step changes the parameter by at
  most ``parameter_step_max`` of the range; within ``criticality_amplitude_ue`` of the trivial
  solution a step is at most ``near_trivial_step_ue`` (or 10 % of the amplitude): the folds
  beside a pitchfork (the C1 quadratic damping folds the branch back within a microstrain or
  two) are resolved when their amplitudes differ by more -- the *resolution* the criticality
  labels are valid at -- and a branch point's first switching step lies inside that zone;
* **the trivial branch** (x = 0 at every parameter value, parametric cases): its branch points
  are computed beforehand as the real eigenvalues of the matrix polynomial f_x(0; lambda)
  (degree <= 2) and the branch is stepped from one to the next, so that two of them are never
  inside one step (the full ODE has tongues a few mHz wide).

Test functions along the curve, between consecutive points:

* fold (saddle-node): the parameter component of the tangent changes sign;
* branch point: ``det [f_y; t^T]`` changes sign (it does not at a fold);
* Hopf: the number of eigenvalues with positive real part changes by a complex pair with
  neither of the above (flagged and located, not continued: periodic modulations are outside
  these equilibrium curves).

Each is located by Brent's method on the arclength inside the step, every trial point being
corrected onto the curve, to ``locate_tol`` in scaled arclength. At a branch point the null
space of ``f_y`` is two-dimensional; the emanating branch starts along the null direction
orthogonal to the parent's tangent (exact for the symmetric pitchforks of these systems),
from a point corrected on the hyperplane ``t_2^T (y - y_bp) = h`` (a first point that falls back
onto the parent is refused). A branch's direction through a branch point is its neighbour's
tangent projected on the two-dimensional null space there (the tangent at the point itself is
ill-defined). A pitchfork is **supercritical** when the emanating branch lies on the side of the
bifurcation where the parent has the extra unstable eigenvalue, **subcritical** otherwise; off
the symmetric subspace, if the two halves go to opposite sides it is **transcritical**. On it
(the trivial solution of the Z2-symmetric parametric cases) a branch point is a symmetric
pitchfork: its halves are images of each other, never transcritical.

Arrivals. A branch that comes back to the trivial solution reaches it at a corner (lambda -
lambda_c ~ |z|, the C1 quadratic damping), which the corrector cuts; it ends at the trivial
branch point whose null vector phi the last step runs along (near a pitchfork the branch is
x ~ z phi, and the four pitchforks of the two tongues have different null vectors) -- a step that
cuts through x = 0 along none of them is refused and halved. A branch that passes a pitchfork
into the symmetric image of the part just traced ends there (the rest is the image).

Diagram assembly (:func:`trace_diagram`): the trivial branch (parametric cases) or the unique
small-response branch at the range's start (primary cases), every branch emanating from a
branch point, and every seed (multi-start Newton on the modulation equations, and equilibria
from direct simulation passed in by the caller) that is not already on a traced branch. A
branch is skipped when its start is a symmetric image (``symmetric_images`` or
``symmetric_image`` of the system) of a traced one: it has the same amplitudes.

The same code traces the full ODE's periodic responses
(:class:`~tail_analysis.harmonic_balance.HarmonicBalanceSystem`): a system that provides
``stability_eigenvalues`` (Floquet exponents) and ``peak_ue`` (its excursion, against the well
edge) is used through them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Sequence

import numpy as np
from scipy.optimize import brentq

from tail_common.config import param, validate
from tail_common.errors import ConfigError, ConvergenceError
from tail_common.parameters import TAILS

from .equilibria import newton
from .modulation import PARAMETERS, ModulationSystem

__all__ = ["ContinuationSettings", "SpecialPoint", "Branch", "Diagram", "trace_diagram", "Continuation"]


@dataclasses.dataclass(frozen=True)
class ContinuationSettings:
    """Step control, tolerances and stopping rules of the continuation."""

    amplitude_scale_ue: float = param(100.0, description="x_s: amplitude that counts as one unit of arclength",
                                      unit="ue", gt=0.0)
    step_initial: float = param(0.01, description="first step, scaled arclength", gt=0.0)
    step_min: float = param(1e-7, description="smallest step before a branch is abandoned", gt=0.0)
    step_max: float = param(0.08, description="largest step, scaled arclength", gt=0.0)
    max_turn_rad: float = param(0.15, description="largest angle between consecutive tangents", unit="rad", gt=0.0)
    max_points: int = param(3000, description="points per branch before it is cut", ge=10)
    max_branches: int = param(40, description="branches per diagram before the search stops", ge=1)
    corrector_tol: float = param(1e-11, description="corrector convergence, scaled", gt=0.0)
    locate_tol: float = param(1e-12, description="special-point location tolerance, scaled arclength", gt=0.0)
    escape_factor: float = param(1.25, description="stop a branch where a tail's excursion passes this multiple of "
                                                   "its well edge", ge=1.0)
    switch_step: float = param(2e-3, description="h: first step onto a branch emanating from a branch point", gt=0.0)
    newton_starts: int = param(24, description="multi-start Newton seeds per parameter value", ge=0)
    newton_seed_values: int = param(6, description="parameter values at which multi-start Newton seeds are sought",
                                    ge=0)
    seed: int = param(0, description="random seed of the multi-start Newton starts", ge=0)
    criticality_amplitude_ue: float = param(
        5.0, description="a pitchfork's criticality is read where its emanating branch reaches this tail amplitude",
        unit="ue", gt=0.0)
    near_trivial_step_ue: float = param(
        0.05, description="largest step while a branch is within criticality_amplitude_ue of the trivial solution "
                          "(or 10 % of its amplitude, if larger): folds beside a pitchfork are resolved when their "
                          "amplitudes differ by more", unit="ue", gt=0.0)
    parameter_step_max: float = param(
        0.02, description="largest parameter change per step, as a fraction of the range (two branch points or "
                          "folds closer than this in the parameter and in amplitude can be missed)", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)
        if not self.step_min < self.step_initial <= self.step_max:
            raise ConfigError("continuation steps must satisfy step_min < step_initial <= step_max")


@dataclasses.dataclass(frozen=True)
class SpecialPoint:
    """A located bifurcation (or end) of a branch.

    ``kind``: ``fold``, ``branch_point``, ``hopf``, or an end: ``range_end``, ``escape``,
    ``closed`` (isola), ``step_too_small``, ``max_points``, ``known_branch_point``.
    ``criticality`` (branch points): ``subcritical``, ``supercritical``, ``transcritical``
    or ``''`` when it could not be decided (e.g. no emanating branch was traced).
    """

    kind: str
    parameter: float
    x: np.ndarray
    amplitudes_ue: np.ndarray
    branch: int
    index: int
    criticality: str = ""
    local_criticality: str = ""


@dataclasses.dataclass
class Branch:
    """One traced curve of equilibria: rows are points in arclength order."""

    id: int
    parameter: np.ndarray      # (N,)
    x: np.ndarray              # (N, n)
    amplitudes_ue: np.ndarray  # (N, m)
    eigenvalues: np.ndarray    # (N, n) complex
    stable: np.ndarray         # (N,) bool
    origin: str
    special: list = dataclasses.field(default_factory=list)

    @property
    def n_unstable(self) -> np.ndarray:
        """Eigenvalues with positive real part, per point."""
        return (self.eigenvalues.real > 0).sum(axis=1)


@dataclasses.dataclass
class Diagram:
    """All branches of one case over one parameter range."""

    system: ModulationSystem
    parameter_name: str
    parameter_range: tuple[float, float]
    branches: list
    labels: tuple[str, ...]
    #: full ODE only (:mod:`~tail_analysis.ode_continuation`): the trivial solution's instability
    #: boundaries from its Floquet multipliers, and the grid step of their scan (Hz)
    trivial_boundaries: list = dataclasses.field(default_factory=list)
    scan_step_hz: float | None = None

    @property
    def special_points(self) -> list:
        """Every special point of every branch."""
        return [sp for b in self.branches for sp in b.special]

    def bifurcations(self, kind: str | None = None) -> list:
        """Folds, branch points and Hopf points (optionally one kind)."""
        kinds = ("fold", "branch_point", "hopf") if kind is None else (kind,)
        return [sp for sp in self.special_points if sp.kind in kinds]

    def stable_states_at(self, value: float) -> list:
        """Stable equilibria at parameter ``value``: one (x, amplitudes, branch id) per crossing.

        Interpolated linearly between the two bracketing points and corrected by Newton at
        fixed parameter; stability is that of the corrected point.
        """
        out = []
        system = self.system.at(self.parameter_name, value)
        for b in self.branches:
            for x in _crossings(b, value):
                try:
                    xc = newton(system.rhs, system.jacobian, x, tol=1e-11, scale=max(1.0, np.abs(x).max()))
                except ConvergenceError:
                    continue
                eig = _stability_eigenvalues(system, xc)
                if np.isfinite(eig).all() and (eig.real < 0).all():
                    out.append((xc, system.amplitudes(xc), b.id))
        return out


def _stability_eigenvalues(system, x: np.ndarray) -> np.ndarray:
    """Eigenvalues whose real parts decide stability.

    Those of f_x for modulation equations, the Floquet exponents for a system that provides
    ``stability_eigenvalues`` (harmonic balance of the full ODE).
    """
    own = getattr(system, "stability_eigenvalues", None)
    if own is not None:
        return own(x)
    jac = system.jacobian(x)
    return np.linalg.eigvals(jac) if np.isfinite(jac).all() else np.full(len(x), np.nan)


def _images(system, x: np.ndarray) -> list:
    """Images of x under the system's symmetries.

    ``symmetric_images`` if the system has one (several symmetries), else its one ``symmetric_image`` (or none).
    """
    many = getattr(system, "symmetric_images", None)
    if many is not None:
        return many(x)
    img = system.symmetric_image(x)
    return [] if img is None else [img]


def _crossings(branch: Branch, value: float) -> list:
    """States of ``branch`` at parameter ``value``.

    Interpolated between bracketing points, or a point within rounding of it (a branch that ends on the
    range's boundary ends there to the last few bits).
    """
    lam = branch.parameter
    tol = 1e-10 * max(1.0, abs(value))
    out = []
    for k in range(len(lam)):
        lo = lam[k] - value
        if abs(lo) <= tol:
            out.append(branch.x[k])
        elif k + 1 < len(lam):
            hi = lam[k + 1] - value
            if abs(hi) > tol and lo * hi < 0.0:
                w = lo / (lo - hi)
                out.append((1 - w) * branch.x[k] + w * branch.x[k + 1])
    return out


@dataclasses.dataclass
class _Point:
    y: np.ndarray          # scaled (x / xs, lambda / ls)
    t: np.ndarray          # unit tangent
    eig: np.ndarray        # eigenvalues of f_x
    det: float             # det of the bordered matrix [f_y; t^T]


class Continuation:
    """Pseudo-arclength continuation of one system in one parameter (see the module docstring).

    Parameters
    ----------
    system : ModulationSystem at any value of the parameter
    parameter : one of :data:`~tail_analysis.modulation.PARAMETERS`
    parameter_range : (low, high) in the parameter's unit; a branch ends where it leaves it
    settings : ContinuationSettings
    """

    def __init__(self, system: ModulationSystem, parameter: str, parameter_range: tuple[float, float],
                 settings: ContinuationSettings = ContinuationSettings()):
        if parameter not in PARAMETERS:
            raise ConfigError(f"continuation parameter {parameter!r} is unknown; accepted: {', '.join(PARAMETERS)}")
        lo, hi = (float(v) for v in parameter_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(f"parameter range {parameter_range!r} is empty; accepted: low < high")
        for value in (lo, hi):
            system.case.with_parameter(parameter, value)  # the range must be valid for the case
        self.base = system
        self.name = parameter
        self.lo, self.hi = lo, hi
        self.settings = settings
        self.xs = settings.amplitude_scale_ue
        self.ls = hi - lo
        self.n = system.dimension
        limits = []
        for label, o in zip(system.labels(), range(system.n_oscillators)):
            if label in TAILS:
                limits.append(settings.escape_factor * system.plant.well_edge_ue(label))
            else:
                limits.append(math.inf)
        self.amplitude_limits = np.array(limits)
        self.n_tails = len(system.tails)
        #: x = 0 solves the system at every parameter value (parametric excitation): pitchforks sit on it.
        self.has_trivial = bool(np.abs(system.rhs(np.zeros(self.n))).max() == 0.0)
        self._cache: dict[float, ModulationSystem] = {}
        self._null_cache: dict[float, np.ndarray] = {}
        #: Scaled parameter values of the trivial solution's branch points, from a polynomial eigenproblem
        #: (None: not available); the trivial branch is stepped so that no step holds two of them.
        self.trivial_branch_points = self._trivial_branch_points() if self.has_trivial else None

    # -- scaled system -----------------------------------------------------------------------------
    def system_at(self, value: float) -> ModulationSystem:
        """The system at parameter ``value`` (cached)."""
        s = self._cache.get(value)
        if s is None:
            if len(self._cache) > 64:
                self._cache.clear()
            s = self._cache[value] = self.base.at(self.name, value, checked=False)
        return s

    def unscale(self, y: np.ndarray) -> tuple[np.ndarray, float]:
        """(x in ue, parameter value) of a scaled point."""
        return y[:-1] * self.xs, float(y[-1] * self.ls)

    def scale(self, x: np.ndarray, value: float) -> np.ndarray:
        """Scaled point of (x, parameter value)."""
        return np.append(np.asarray(x, dtype=float) / self.xs, value / self.ls)

    def residual(self, y: np.ndarray) -> np.ndarray:
        """f(x; lambda) / x_s."""
        x, lam = self.unscale(y)
        return self.system_at(lam).rhs(x) / self.xs

    def jacobian(self, y: np.ndarray) -> np.ndarray:
        """[f_x, f_lambda lambda_s / x_s], shape (n, n + 1), in scaled variables."""
        x, lam = self.unscale(y)
        s = self.system_at(lam)
        return np.column_stack([s.jacobian(x), s.parameter_derivative(x, self.name) * self.ls / self.xs])

    def tangent(self, y: np.ndarray, border: np.ndarray) -> tuple[np.ndarray, float]:
        """Unit tangent oriented like ``border``, and det of the bordered matrix [f_y; tangent^T]."""
        A = np.vstack([self.jacobian(y), border])
        rhs = np.zeros(self.n + 1)
        rhs[-1] = 1.0
        t = np.linalg.solve(A, rhs)
        t /= np.linalg.norm(t)
        A[-1] = t
        return t, float(np.linalg.det(A))

    def correct(self, y_pred: np.ndarray, normal: np.ndarray, anchor: np.ndarray | None = None,
                offset: float = 0.0) -> tuple[np.ndarray, int]:
        """Newton onto f = 0 within the hyperplane normal^T (y - anchor) = offset; returns (y, iterations)."""
        anchor = y_pred if anchor is None else anchor
        y = y_pred.copy()
        tol = self.settings.corrector_tol
        A = None
        last = np.inf
        for it in range(1, 11):
            r = np.append(self.residual(y), normal @ (y - anchor) - offset)
            if A is None:
                # Chord iterations: the Jacobian is refreshed only when convergence slows down.
                A = np.vstack([self.jacobian(y), normal])
            try:
                dy = np.linalg.solve(A, -r)
            except np.linalg.LinAlgError:
                raise ConvergenceError("singular corrector matrix") from None
            step = np.linalg.norm(dy)
            if step > 0.25 * last:
                A = None
            last = step
            y = y + dy
            if not np.isfinite(y).all():
                break
            if step <= tol * (1.0 + np.linalg.norm(y)):
                if np.linalg.norm(self.residual(y)) <= 1e3 * tol * (1.0 + np.linalg.norm(y)):
                    return y, it
        raise ConvergenceError("corrector did not converge")

    def point(self, y: np.ndarray, border: np.ndarray) -> _Point:
        """Tangent, stability eigenvalues and test functions at a point on the curve."""
        t, det = self.tangent(y, border)
        x, lam = self.unscale(y)
        return _Point(y, t, _stability_eigenvalues(self.system_at(lam), x), det)

    def excursions(self, x: np.ndarray) -> np.ndarray:
        """Each oscillator's largest excursion (ue), against the model's validity.

        The system's ``peak_ue`` if it has one (harmonic balance: the peak of the whole series), else the
        amplitudes (first order).
        """
        return getattr(self.base, "peak_ue", self.base.amplitudes)(x)

    def _trivial_branch_points(self) -> list | None:
        """Where f_x(0; lambda) is singular inside the range: the real eigenvalues of a matrix polynomial.

        At x = 0 the Jacobian is a polynomial of degree <= 2 in the parameter for both systems (affine for the
        modulation equations; the inertia omega^2 and tracking absorbers make it quadratic in the frequency for
        the harmonic balance). It is fitted exactly from three values, checked at a fourth, and the quadratic
        eigenproblem (A + B s + C s^2) v = 0 is solved through its companion form. A narrow instability
        interval (a higher-order parametric tongue of the full ODE is a few mHz wide) can lie inside one
        continuation step, where the sign of the test function changes twice; these values let the trivial
        branch be stepped from one branch point to the next. None if the fit check fails.
        """
        zero = np.zeros(self.n)
        mid, half = 0.5 * (self.lo + self.hi), 0.5 * (self.hi - self.lo)

        def jac(s_value: float) -> np.ndarray:
            return self.system_at(mid + half * s_value).jacobian(zero)

        j_m, j_0, j_p = jac(-1.0), jac(0.0), jac(1.0)
        a, b, c = j_0, 0.5 * (j_p - j_m), 0.5 * (j_p + j_m) - j_0
        check = jac(0.5)
        scale = max(float(np.abs(check).max()), 1e-300)
        if np.abs(a + 0.5 * b + 0.25 * c - check).max() > 1e-9 * scale:
            return None
        n = self.n
        left = np.block([[np.zeros((n, n)), np.eye(n)], [-a, -b]])
        right = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), c]])
        from scipy.linalg import eigvals

        with np.errstate(divide="ignore", invalid="ignore"):
            roots = eigvals(left, right)
        real = roots[np.isfinite(roots) & (np.abs(roots.imag) <= 1e-9) & (np.abs(roots.real) <= 1.0)].real
        values = np.unique(np.round((mid + half * np.sort(real)) / self.ls, 14))
        return [float(v) for v in values]

    def _step_cap(self, p: _Point) -> float:
        """Largest scaled step from ``p``: the parameter-step limit, and the fine steps near the trivial solution.

        Within ``criticality_amplitude_ue`` of the trivial solution (where pitchforks are) steps are at most
        ``near_trivial_step_ue``, so that the small folds beside a pitchfork and the branch's arrival at the
        trivial solution are resolved; approaching that zone the step shrinks so as not to jump over it.
        """
        st = self.settings
        t_lam = max(abs(float(p.t[-1])), 1e-300)
        cap = st.parameter_step_max / t_lam
        if self.trivial_branch_points and np.abs(p.y[:-1]).max() == 0.0:
            # Along the trivial solution: end the step between the next branch point and the one after it.
            ahead = sorted(abs(v - p.y[-1]) for v in self.trivial_branch_points
                           if (v - p.y[-1]) * np.sign(p.t[-1]) > 1e-13)
            if ahead:
                reach = 0.5 * (ahead[0] + ahead[1]) if len(ahead) > 1 else 1.05 * ahead[0]
                cap = min(cap, reach / t_lam)
        elif self.has_trivial:
            amp = float(self.excursions(p.y[:-1] * self.xs)[: self.n_tails].max())
            if amp > 0.0:
                near = max(st.near_trivial_step_ue, 0.1 * amp)
                cap = min(cap, max(near, amp - st.criticality_amplitude_ue) / self.xs)
        return cap

    # -- tracing -----------------------------------------------------------------------------------
    def trace(self, start: _Point, *, stop_at_known: Sequence[np.ndarray] = (), closed_check: bool = True,
              skip_first_bp: bool = False) -> tuple[list, list]:
        """Follow the curve from ``start`` along its tangent until an end condition.

        Returns (points, events) with events ``(kind, index_after, point)`` for special points
        inserted in the point list at ``index_after``; a branch point in ``stop_at_known`` (scaled
        y) ends the trace there.
        """
        st = self.settings
        points = [start]
        events: list = []
        ds = st.step_initial
        lo_s, hi_s = self.lo / self.ls, self.hi / self.ls
        while True:
            if len(points) >= st.max_points:
                events.append(("max_points", len(points) - 1, points[-1]))
                return points, events
            cur = points[-1]
            ds = min(ds, self._step_cap(cur))
            corner = None
            try:
                y_new, iters = self.correct(cur.y + ds * cur.t, cur.t)
                new = self.point(y_new, cur.t)
                turn = math.acos(max(-1.0, min(1.0, float(new.t @ cur.t))))
                jump = np.linalg.norm(y_new - cur.y)
                ok = turn <= st.max_turn_rad and jump <= 2.0 * ds
                if ok:
                    # Back at the trivial solution: with the C1 quadratic damping a pitchfork's branch has a
                    # corner at x = 0 (lambda - lambda_c ~ |z|), which the corrector cuts without a sign change
                    # of the test functions; the branch ends at the branch point it reaches. A step that cuts
                    # through x = 0 away from every known one is refused (halved).
                    corner = self._through_origin(cur, new, ds, stop_at_known)
                    ok = corner is not False
            except (ConvergenceError, np.linalg.LinAlgError):
                ok = False
            if not ok:
                ds *= 0.5
                if ds < st.step_min:
                    events.append(("step_too_small", len(points) - 1, cur))
                    return points, events
                continue
            lam_new = new.y[-1]
            # Leaving the range: end exactly on its boundary.
            if lam_new < lo_s or lam_new > hi_s:
                bound = lo_s if lam_new < lo_s else hi_s
                end = self._locate(cur, ds, lambda p: p.y[-1] - bound)
                if end is not None and np.linalg.norm(end.y - cur.y) > 1e-12:
                    points.append(end)
                events.append(("range_end", len(points) - 1, points[-1]))
                return points, events
            if (self.excursions(new.y[:-1] * self.xs) > self.amplitude_limits).any():
                points.append(new)
                events.append(("escape", len(points) - 1, new))
                return points, events
            if corner is not None:
                points.append(corner)
                events.append(("branch_point", len(points) - 1, corner))
                events.append(("known_branch_point", len(points) - 1, corner))
                return points, events
            # Special points inside (cur, new).
            found = self._special_in(cur, new, ds)
            stop = False
            for kind, p in found:
                if kind == "branch_point" and skip_first_bp and len(points) == 1:
                    continue
                points.append(p)
                events.append((kind, len(points) - 1, p))
                if kind == "branch_point" and (any(np.linalg.norm(p.y - k) < 1e-6 for k in stop_at_known)
                                               or self._into_image(cur, p, new)):
                    events.append(("known_branch_point", len(points) - 1, p))
                    stop = True
                    break
            if stop:
                return points, events
            points.append(new)
            if closed_check and len(points) > 10 and np.linalg.norm(new.y - start.y) < 0.5 * ds \
                    and new.t @ start.t > 0.9:
                events.append(("closed", len(points) - 1, new))
                return points, events
            ds = min(st.step_max, 1.3 * ds) if iters <= 3 else ds

    def _through_origin(self, a: _Point, b: _Point, ds: float, known: Sequence[np.ndarray]) -> _Point | None | bool:
        """The trivial branch point the segment a-b reaches, if it cuts through x = 0.

        None: the segment does not pass by x = 0. Otherwise the known trivial branch point whose null
        vector (of f_x at x = 0) the segment runs along -- near a pitchfork the branch is x ~ z phi, phi that
        null vector, which tells the four pitchforks of the two instability tongues apart -- among those
        within 2 ds in the parameter; ``False`` when none fits (the caller halves the step).
        """
        xa, xb = a.y[:-1], b.y[:-1]
        d = xb - xa
        dd = float(d @ d)
        if dd == 0.0:
            return None
        w = -float(xa @ d) / dd
        if not 0.0 < w < 1.0:
            return None
        gap = np.linalg.norm(xa + w * d)
        if gap > 0.25 * min(np.linalg.norm(xa), np.linalg.norm(xb)):
            return None
        lam = a.y[-1] + w * (b.y[-1] - a.y[-1])
        direction = d / math.sqrt(dd)
        best, best_k = 0.9, None
        for k in known:
            if np.abs(k[:-1]).max() == 0.0 and abs(k[-1] - lam) <= 2.0 * ds:
                alignment = abs(float(self._trivial_null_vector(k) @ direction))
                if alignment > best:
                    best, best_k = alignment, k
        if best_k is None:
            return False
        # Tangent of the arriving branch: along the segment (the trivial branch's is e_lambda).
        p = self.point(best_k, b.y - a.y)
        return _Point(best_k, (b.y - a.y) / np.linalg.norm(b.y - a.y), p.eig, p.det)

    def _into_image(self, before: _Point, bp: _Point, after: _Point) -> bool:
        """Tell whether the curve continues past branch point ``bp`` into the symmetric image of the part traced.

        At a pitchfork whose emanating branch is being followed, the two halves meet at the branch point and
        are images of each other under a symmetry that fixes it: the rest is the image (the branch ends there).
        """
        for img_bp, img_before in zip(_images(self.base, bp.y[:-1]), _images(self.base, before.y[:-1])):
            if np.linalg.norm(img_bp - bp.y[:-1]) > 1e-9 * max(1.0, float(np.linalg.norm(bp.y))):
                continue
            mirrored = np.append(img_before, before.y[-1]) - bp.y
            ahead = after.y - bp.y
            norms = float(np.linalg.norm(mirrored) * np.linalg.norm(ahead))
            if norms > 0.0 and float(mirrored @ ahead) / norms > 0.99:
                return True
        return False

    def _trivial_null_vector(self, k: np.ndarray) -> np.ndarray:
        """Unit null vector of f_x at the trivial branch point ``k`` (scaled y), cached."""
        key = float(k[-1])
        v = self._null_cache.get(key)
        if v is None:
            x, lam = self.unscale(k)
            _, _, vt = np.linalg.svd(self.system_at(lam).jacobian(x))
            v = self._null_cache[key] = vt[-1]
        return v

    def _at(self, base: _Point, s: float) -> _Point:
        y, _ = self.correct(base.y + s * base.t, base.t)
        return self.point(y, base.t)

    def _locate(self, base: _Point, ds: float, fun) -> _Point | None:
        """Point of zero ``fun`` between ``base`` (s = 0) and s = ds."""
        cache: dict[float, _Point] = {}

        def g(s: float) -> float:
            if s not in cache:
                cache[s] = base if s == 0.0 else self._at(base, s)
            return fun(cache[s])

        try:
            s_star = brentq(g, 0.0, ds, xtol=self.settings.locate_tol, rtol=4 * np.finfo(float).eps)
        except (ValueError, ConvergenceError):
            return None
        return cache.get(s_star) or self._at(base, s_star)

    def _special_in(self, a: _Point, b: _Point, ds: float) -> list:
        """Folds, branch points and Hopf points between consecutive points a and b."""
        found = []
        fold = a.t[-1] * b.t[-1] < 0.0
        bp = a.det * b.det < 0.0
        if bp:
            p = self._locate(a, ds, lambda q: q.det)
            if p is not None:
                found.append(("branch_point", p))
        elif fold:
            p = self._locate(a, ds, lambda q: q.t[-1])
            if p is not None:
                found.append(("fold", p))
        else:
            na, nb = (a.eig.real > 0).sum(), (b.eig.real > 0).sum()
            if abs(int(na) - int(nb)) == 2 and _hopf_pair(a.eig) is not None and _hopf_pair(b.eig) is not None:
                p = self._locate(a, ds, lambda q: _hopf_pair(q.eig) if _hopf_pair(q.eig) is not None else 0.0)
                if p is not None:
                    found.append(("hopf", p))
        return found

    def start_point(self, x: np.ndarray, value: float, direction: np.ndarray | None = None) -> _Point:
        """Point on the curve at (x, value), tangent oriented along ``direction`` (default: increasing parameter)."""
        y = self.scale(x, value)
        border = np.zeros(self.n + 1)
        border[-1] = 1.0
        if direction is not None:
            border = np.asarray(direction, dtype=float)
        try:
            return self.point(y, border)
        except np.linalg.LinAlgError:
            # At a fold the parameter is not a good border: use the null vector of f_y.
            _, _, vt = np.linalg.svd(self.jacobian(y))
            return self.point(y, vt[-1])

    def null_directions(self, y: np.ndarray) -> np.ndarray:
        """Right null space of f_y at a branch point: two unit vectors (rows), smallest singular values."""
        _, _, vt = np.linalg.svd(self.jacobian(y))
        return vt[-2:]

    def switch(self, bp: _Point, direction: np.ndarray) -> _Point | None:
        """First point of the branch emanating from ``bp`` along ``direction`` (a unit null vector).

        Off the trivial solution the first step is at most half of ``near_trivial_step_ue``, so that a fold
        beside the pitchfork is not stepped over.
        """
        h = self.settings.switch_step
        if np.abs(bp.y[:-1]).max() == 0.0:
            h = min(h, 0.5 * self.settings.near_trivial_step_ue / self.xs)
        for _ in range(6):
            try:
                y, _ = self.correct(bp.y + h * direction, direction, anchor=bp.y, offset=h)
            except ConvergenceError:
                h *= 0.5
                continue
            if np.linalg.norm(y - bp.y) > 0.5 * h:
                return self.point(y, direction)
            h *= 0.5
        return None


def _hopf_pair(eig: np.ndarray) -> float | None:
    """Signed real part of the complex eigenvalue closest to the imaginary axis (None if all real)."""
    scale = max(1.0, float(np.abs(eig).max()))
    cplx = eig[np.abs(eig.imag) > 1e-8 * scale]
    if cplx.size == 0:
        return None
    return float(cplx.real[np.argmin(np.abs(cplx.real))])


def _random_starts(system: ModulationSystem, count: int, rng: np.random.Generator) -> np.ndarray:
    """Random starts of the branch search.

    Tail amplitudes uniform up to the well edge (1000 ue for a tail without one: linear or hardening; small ones
    are reached from the trivial solution's branch points anyway), absorber amplitudes log-uniform in 1e-2..1e3,
    phases uniform.
    """
    n = system.n_oscillators
    amp = np.empty((n, count))
    for o, label in enumerate(system.labels()):
        if label in TAILS:
            edge = system.plant.well_edge_ue(label)
            amp[o] = rng.uniform(0.0, edge if math.isfinite(edge) else 1000.0, size=count)
        else:
            amp[o] = 10.0 ** rng.uniform(-2.0, 3.0, size=count)
    phase = rng.uniform(0.0, 2 * math.pi, size=(n, count))
    x = np.empty((system.dimension, count))
    x[0::2], x[1::2] = amp * np.cos(phase), -amp * np.sin(phase)
    return x.T


class _Builder:
    """Assembles a :class:`Diagram` (see :func:`trace_diagram`)."""

    def __init__(self, cont: Continuation):
        self.c = cont
        self.branches: list[Branch] = []
        self.bps: list[dict] = []  # {"y": scaled point, "covered": [unit directions], "done": bool, "sp": ...}

    def images(self, y: np.ndarray) -> list:
        """Images of a scaled point under every symmetry of the system (same amplitudes)."""
        return [np.append(img, y[-1]) for img in _images(self.c.base, y[:-1])]

    def register_bp(self, p: _Point, directions: Iterable[np.ndarray]) -> dict:
        for bp in self.bps:
            if np.linalg.norm(bp["y"] - p.y) < 1e-6:
                bp["covered"].extend(directions)
                return bp
        # The symmetric image of a handled branch point only has image branches (same amplitudes).
        is_image = any(np.linalg.norm(img - p.y) > 1e-6 and any(np.linalg.norm(b["y"] - img) < 1e-6 for b in self.bps)
                       for img in self.images(p.y))
        bp = {"y": p.y, "point": p, "covered": list(directions), "done": is_image, "sp": []}
        self.bps.append(bp)
        return bp

    def covered(self, bp: dict, d: np.ndarray) -> bool:
        y = bp["y"]
        dirs = list(bp["covered"])
        for k, img in enumerate(self.images(y)):
            if np.linalg.norm(img - y) < 1e-6:
                # A symmetry that fixes the branch point maps a covered direction to a covered one.
                dirs += [self.images(v + y)[k] - y for v in bp["covered"]]
        return any(float(d @ v) > 0.9 for v in dirs)

    def on_existing(self, x: np.ndarray, value: float) -> bool:
        """Tell whether equilibrium (x, value) is on a traced branch (or its symmetric image)."""
        c = self.c
        system = c.system_at(value)
        candidates = [x] + _images(system, x)
        scale = c.xs
        amps = system.amplitudes(x)
        for b in self.branches:
            for xi in _crossings(b, value):
                # Cheap screen on the amplitudes (invariant under the symmetry) before a Newton refinement.
                if np.abs(system.amplitudes(xi) - amps).max() > 0.1 * scale + 0.1 * amps.max():
                    continue
                try:
                    xc = newton(system.rhs, system.jacobian, xi, tol=1e-12, scale=max(1.0, np.abs(xi).max()))
                except ConvergenceError:
                    continue
                if any(np.abs(xc - cand).max() <= 1e-6 * max(scale, np.abs(cand).max()) for cand in candidates):
                    return True
        return False

    def add_branch(self, points: list, events: list, origin: str) -> Branch:
        c = self.c
        bid = len(self.branches)
        ys = np.array([p.y for p in points])
        x = ys[:, :-1] * c.xs
        lam = ys[:, -1] * c.ls
        eig = np.array([p.eig for p in points])
        branch = Branch(id=bid, parameter=lam, x=x, amplitudes_ue=c.base.amplitudes(x.T).T, eigenvalues=eig,
                        stable=(eig.real < 0).all(axis=1), origin=origin)
        arrivals = {id(p) for kind, _, p in events if kind == "known_branch_point"}
        for kind, idx, p in events:
            if kind == "known_branch_point":
                continue
            xk, lk = c.unscale(p.y)
            sp = SpecialPoint(kind, lk, xk, c.base.amplitudes(xk), bid, idx)
            branch.special.append(sp)
            if kind == "branch_point":
                # Passing through covers both directions; arriving at a known one only the way back. The
                # tangent at the branch point itself is ill-defined (the bordered matrix is singular there):
                # the branch's direction is its neighbour's tangent (oriented along the trace) in the null space.
                t = self._branch_direction(p, points[idx - 1] if idx > 0 else points[min(idx + 1, len(points) - 1)])
                bp = self.register_bp(p, [-t] if id(p) in arrivals else [t, -t])
                bp["sp"].append((branch, len(branch.special) - 1, idx))
        self.branches.append(branch)
        return branch

    def _branch_direction(self, bp: _Point, neighbour: _Point) -> np.ndarray:
        """Unit direction of a branch through branch point ``bp``.

        ``neighbour``'s tangent projected on the two-dimensional null space of f_y there.
        """
        t = neighbour.t
        null = self.c.null_directions(bp.y)
        v = null.T @ (null @ t)
        norm = float(np.linalg.norm(v))
        return v / norm if norm > 0.5 else t

    def trace_from(self, start: _Point, origin: str, both_ways: bool) -> None:
        known = [bp["y"] for bp in self.bps]
        fwd, ev_f = self.c.trace(start, stop_at_known=known)
        if both_ways and not any(k == "closed" for k, _, _ in ev_f):
            back_start = _Point(start.y, -start.t, start.eig, -start.det)
            bwd, ev_b = self.c.trace(back_start, stop_at_known=known)
            n_b = len(bwd)
            points = bwd[::-1] + fwd[1:]
            events = [(k, n_b - 1 - i, p) for k, i, p in ev_b] + [(k, n_b - 1 + i, p) for k, i, p in ev_f if i > 0]
            events.sort(key=lambda e: e[1])
        else:
            points, events = fwd, ev_f
        self.add_branch(points, events, origin)

    def switch_all(self) -> None:
        """Branch switching at every branch point not yet handled (new ones are appended as found)."""
        c = self.c
        i = 0
        while i < len(self.bps) and len(self.branches) < c.settings.max_branches:
            bp = self.bps[i]
            i += 1
            if bp["done"]:
                continue
            bp["done"] = True
            p0 = bp["point"]
            null = c.null_directions(p0.y)
            # Parent tangent(s) are covered; the emanating direction is orthogonal to them.
            parent = bp["covered"][0]
            d = null[0] - (null[0] @ parent) * parent
            if np.linalg.norm(d) < 0.5:
                d = null[1] - (null[1] @ parent) * parent
            d /= np.linalg.norm(d)
            for sign in (1.0, -1.0):
                direction = sign * d
                if self.covered(bp, direction):
                    continue
                first = c.switch(p0, direction)
                if first is None:
                    continue
                step = first.y - p0.y
                if abs(float(step @ parent)) > 0.5 * np.linalg.norm(step):
                    continue  # the corrector fell back onto the parent branch
                bp["covered"].append(direction)
                start = _Point(p0.y, direction, p0.eig, 0.0)
                known = [b["y"] for b in self.bps]
                pts, ev = c.trace(_Point(first.y, first.t, first.eig, first.det), stop_at_known=known)
                self.add_branch([start] + pts, [(k, j + 1, q) for k, j, q in ev], origin=(
                    f"branch point at {c.name} = {p0.y[-1] * c.ls:.6g}"))

    def label_all(self) -> None:
        """Criticality of every branch point, from the branches that start or end there."""
        c = self.c
        n_t = len(c.base.tails)
        for bp in self.bps:
            if not bp["sp"]:
                continue
            local, effective = [], []
            for b in self.branches:
                ys = np.column_stack([b.x / c.xs, b.parameter / c.ls])
                for end in (0, -1):
                    if len(ys) < 2 or np.linalg.norm(ys[end] - bp["y"]) > 1e-6:
                        continue
                    order = slice(None) if end == 0 else slice(None, None, -1)
                    lam = b.parameter[order]
                    amp = b.amplitudes_ue[order][:, :n_t].max(axis=1)
                    local.append(self._local_side(bp["point"], (lam[1] - lam[0]) / c.ls))
                    big = np.flatnonzero(amp >= c.settings.criticality_amplitude_ue)
                    k = big[0] if big.size else len(lam) - 1
                    effective.append((lam[k] - lam[0]) / c.ls)
            self._label(bp, local, effective)

    def _local_side(self, bp: _Point, first_offset: float) -> float:
        """Side (sign of the parameter offset) of the emanating branch as its amplitude -> 0.

        Off the trivial solution the reduced equation is z' = sigma (lambda - lambda_c) z + c2 |z| z
        with c2 = psi^T N(phi) / psi^T phi, N the quadratic-damping part (degree 2), phi and psi the
        right and left null vectors of f_x: the branch lies at lambda - lambda_c = -c2 |z| / sigma.
        Elsewhere (or if c2 vanishes) ``first_offset``, the scaled offset of the nearest point, is used.
        """
        c = self.c
        x, lam = c.unscale(bp.y)
        if np.abs(x).max() == 0.0:
            system = c.system_at(lam)
            J = system.jacobian(x)
            _, _, vt = np.linalg.svd(J)
            phi = vt[-1]
            _, _, wt = np.linalg.svd(J.T)
            psi = wt[-1]
            c2 = float(psi @ system.quadratic_part(phi)) / float(psi @ phi)
            # sigma = d(critical eigenvalue)/d lambda = psi^T f_x,lambda phi / psi^T phi; f_x is affine in
            # lambda, so the central difference is exact up to rounding.
            h = 1e-6 * c.ls
            d_j = (c.system_at(lam + h).jacobian(x) - c.system_at(lam - h).jacobian(x)) / (2 * h)
            rate = float(psi @ d_j @ phi) / float(psi @ phi)
            if abs(c2) > 1e-12 * np.abs(J).max() and rate != 0.0:
                return -c2 / rate
        return first_offset

    def _label(self, bp: dict, local: list, effective: list) -> None:
        """Sub/supercritical from the side the emanating branch lies on (module docstring)."""
        branch, _, idx = bp["sp"][0]
        n_u = branch.n_unstable
        lam = branch.parameter
        before, after = max(idx - 1, 0), min(idx + 1, len(lam) - 1)
        if n_u[after] == n_u[before] or lam[after] == lam[before]:
            return
        # The side of the branch point on which the parent has the extra unstable eigenvalue.
        unstable_side = np.sign(lam[after] - lam[before]) * (1 if n_u[after] > n_u[before] else -1)

        # On the symmetric subspace (the trivial solution of the parametric cases, u -> -u) a branch point is a
        # symmetric pitchfork: the branches that meet there are one branch and its image, on one side. Halves
        # on opposite sides (transcritical) are only possible off it; there they mean a bookkeeping error,
        # reported as undecided ('').
        symmetric = any(np.linalg.norm(img - bp["y"]) < 1e-12 for img in self.images(bp["y"]))

        def name(offsets: list) -> str:
            signs = {int(np.sign(s)) for s in offsets if abs(s) > 1e-13}
            if not signs:
                return ""
            if len(signs) > 1:
                return "" if symmetric else "transcritical"
            return "supercritical" if signs.pop() == unstable_side else "subcritical"

        for b, k, _ in bp["sp"]:
            b.special[k] = dataclasses.replace(b.special[k], criticality=name(effective),
                                               local_criticality=name(local))


def trace_diagram(system: ModulationSystem, parameter: str, parameter_range: tuple[float, float],
                  settings: ContinuationSettings = ContinuationSettings(),
                  seeds: Sequence[tuple[float, np.ndarray]] = ()) -> Diagram:
    """Every branch of equilibria of ``system`` over ``parameter_range`` (see the module docstring).

    Parameters
    ----------
    system : the case; its value of ``parameter`` is ignored
    parameter : ``frequency_hz``, ``amplitude_g`` or ``gain``
    parameter_range : (low, high)
    settings : ContinuationSettings
    seeds : extra starting guesses ``(parameter value, x)``, e.g. equilibria estimated from direct
        simulation of the full ODE (:mod:`tail_analysis.census`); each is Newton-corrected and
        traced both ways unless already on a branch. A seed that does not converge is skipped.

    Raises
    ------
    ConvergenceError if the first branch cannot be started.
    """
    cont = Continuation(system, parameter, parameter_range, settings)
    builder = _Builder(cont)
    lo, hi = cont.lo, cont.hi
    first = cont.system_at(lo)
    zero = np.zeros(first.dimension)
    if np.abs(first.rhs(zero)).max() == 0.0:
        builder.trace_from(cont.start_point(zero, lo), "trivial", both_ways=False)
    else:
        # Primary resonance: the small response at the range's start, from its linearisation.
        x0 = np.linalg.solve(first.jacobian(zero), -first.rhs(zero))
        try:
            x = newton(first.rhs, first.jacobian, x0, scale=max(1.0, np.abs(x0).max()))
        except ConvergenceError as err:
            raise ConvergenceError(f"{system.case.case}: no equilibrium at {parameter} = {lo:g} to start from: "
                                   f"{err}") from None
        if (cont.excursions(x) > cont.amplitude_limits).any():
            raise ConvergenceError(f"{system.case.case}: at {parameter} = {lo:g} the only response is beyond "
                                   f"{settings.escape_factor:g} x a tail's well edge (the model's validity); "
                                   "lower the excitation")
        builder.trace_from(cont.start_point(x, lo), "start of range", both_ways=False)
    builder.switch_all()
    candidates = list(seeds)
    rng = np.random.default_rng(settings.seed)
    n_values = settings.newton_seed_values
    for value in (np.linspace(lo, hi, n_values + 2)[1:-1] if n_values else ()):
        for x0 in _random_starts(system, settings.newton_starts, rng):
            candidates.append((float(value), x0))
    seen: list = []  # converged seeds already handled: (value, amplitudes)
    for value, x0 in candidates:
        if len(builder.branches) >= settings.max_branches:
            break
        if not lo <= value <= hi:
            continue
        s = cont.system_at(float(value))
        try:
            x = newton(s.rhs, s.jacobian, np.asarray(x0, dtype=float), scale=max(1.0, np.abs(x0).max()), max_iter=30,
                       stall_limit=1)
        except ConvergenceError:
            continue
        amps = s.amplitudes(x)
        if any(v == value and np.abs(a - amps).max() <= 1e-6 * max(cont.xs, amps.max()) for v, a in seen):
            continue
        seen.append((value, amps))
        if (cont.excursions(x) > cont.amplitude_limits).any() or builder.on_existing(x, float(value)):
            continue
        try:
            start = cont.start_point(x, float(value))
        except np.linalg.LinAlgError:
            continue
        builder.trace_from(start, f"seed at {parameter} = {value:.6g}", both_ways=True)
        builder.switch_all()
    builder.label_all()
    return Diagram(system=system, parameter_name=parameter, parameter_range=(lo, hi), branches=builder.branches,
                   labels=system.labels())
