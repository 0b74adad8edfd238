"""Periodically modulated responses: periodic orbits of the modulation equations born at their Hopf points.

At a Hopf point of the modulation equations (a complex pair of eigenvalues +/- i beta crossing the
imaginary axis) a family of periodic orbits of the *slow* flow starts: the tails' response is then
no longer a steady sinusoid but an amplitude- and phase-modulated one, with modulation period
T = 2 pi / beta near the Hopf point -- a quasi-periodic response of the ODE (its Neimark-Sacker
point; :mod:`~tail_analysis.ode_continuation`). This module continues that family in the
parameter by shooting:

* unknowns (x0, T, lambda): a point of the orbit, its period (s), the parameter; equations
  phi_T(x0; lambda) - x0 = 0 (the flow over one period, classic RK4 with ``steps`` steps in the
  normalised time s = t / T, with the variational equations for M = d phi / d x0; the parameter
  sensitivity by a difference of two flows), chord Newton iterations, a phase condition
  f(x0_prev) . (x0 - x0_prev) = 0 and the pseudo-arclength condition, in variables scaled as for the
  equilibria (x / 100 ue, T / T_Hopf, lambda / the range);
* the first orbit: x0 = x_H + eps Re(v), T = 2 pi / beta, lambda = lambda_H (v the critical
  eigenvector, eps = ``start_amplitude_ue``), corrected on the hyperplane (x0 - x_H) . Re(v) = eps
  -- the tangent of the family at the Hopf point;
* stability: the Floquet multipliers of the orbit (eigenvalues of M) without the trivial one
  (the closest to 1): stable when all others lie inside the unit circle;
* the amplitude envelope: the smallest and largest a_o(t) = sqrt(p_o^2 + q_o^2) of each oscillator
  over the orbit (RK4 samples), i.e. the band in which the modulated response's amplitude swings.

A family ends when it leaves the range, when an envelope passes ``escape_factor`` x a tail's well
edge, when its period exceeds ``max_period_factor`` x T_Hopf (approaching a homoclinic orbit),
when it shrinks back onto an equilibrium (another Hopf point), after ``max_points`` or when the
corrector fails at the smallest step.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tail_common.config import param, validate
from tail_common.errors import ConvergenceError
from tail_common.parameters import TAILS

from .continuation import Diagram, SpecialPoint
from .modulation import ModulationSystem


__all__ = ["ModulatedSettings", "ModulatedBranch", "flow", "continue_from_hopf", "demodulated_amplitude",
           "modulation_period_s"]


@dataclasses.dataclass(frozen=True)
class ModulatedSettings:
    """Shooting, step control and stopping rules for the modulated-response families."""

    steps: int = param(120, description="RK4 steps per modulation period", ge=16)
    start_amplitude_ue: float = param(0.5, description="eps: size of the first orbit along the critical eigenvector",
                                      unit="ue", gt=0.0)
    step: float = param(0.02, description="first continuation step, scaled arclength", gt=0.0)
    step_max: float = param(0.08, description="largest continuation step, scaled arclength", gt=0.0)
    step_min: float = param(1e-5, description="smallest step before the family is abandoned", gt=0.0)
    max_points: int = param(60, description="orbits per family", ge=2)
    max_period_factor: float = param(20.0, description="end when the period exceeds this x the Hopf period", gt=1.0)
    escape_factor: float = param(1.25, description="end where an envelope passes this x a tail's well edge", ge=1.0)
    tolerance: float = param(1e-9, description="corrector convergence, scaled", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass
class ModulatedBranch:
    """One family of periodic orbits of the modulation equations, rows in continuation order."""

    hopf: SpecialPoint
    parameter_name: str
    parameter: np.ndarray          # (N,)
    period_s: np.ndarray           # (N,) modulation period
    x0: np.ndarray                 # (N, n) a point of each orbit
    envelope_min_ue: np.ndarray    # (N, m) smallest amplitude of each oscillator over the orbit
    envelope_max_ue: np.ndarray    # (N, m) largest
    multipliers: np.ndarray        # (N, n - 1) nontrivial Floquet multipliers
    stable: np.ndarray             # (N,)
    end: str                       # why the family ended


def flow(system: ModulationSystem, x0: np.ndarray, period_s: float, steps: int, derivatives: bool = True):
    """Flow of the modulation equations over ``period_s`` (RK4, ``steps`` steps), with its state derivative.

    Returns (trajectory (steps + 1, n), M = d phi / d x0 (n, n) or None). In the normalised time s = t / T:
    x' = T f(x) and Phi' = T f_x Phi, the products f_x Phi by one-sided differences along Phi's columns,
    evaluated with x in one batched call of the right-hand side per stage (relative error ~1e-7, ample for
    Newton's matrix and the Floquet multipliers).
    """
    n = len(x0)
    h = 1.0 / steps
    T = period_s

    def rates(x, phi):
        if phi is None:
            return T * system.rhs(x), None
        eps = 1e-7 * max(1.0, float(np.abs(x).max())) / np.maximum(np.abs(phi).max(axis=0), 1e-300)
        f = system.rhs(np.column_stack([x, x[:, None] + phi * eps[None, :]]))
        return T * f[:, 0], T * (f[:, 1:] - f[:, :1]) / eps[None, :]

    x = np.array(x0, dtype=float)
    phi = np.eye(n) if derivatives else None
    traj = [x.copy()]
    for _ in range(steps):
        k1 = rates(x, phi)
        k2 = rates(x + 0.5 * h * k1[0], None if phi is None else phi + 0.5 * h * k1[1])
        k3 = rates(x + 0.5 * h * k2[0], None if phi is None else phi + 0.5 * h * k2[1])
        k4 = rates(x + h * k3[0], None if phi is None else phi + h * k3[1])
        x = x + h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        if phi is not None:
            phi = phi + h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if not np.isfinite(x).all():
            raise ConvergenceError("the modulation flow diverged")
        traj.append(x.copy())
    return np.array(traj), phi


class _Shooting:
    """The scaled shooting system of one case: y = (x0 / xs, T / Ts, lambda / ls)."""

    def __init__(self, base: ModulationSystem, parameter: str, parameter_range, period_scale: float,
                 settings: ModulatedSettings):
        self.base, self.name, self.settings = base, parameter, settings
        self.lo, self.hi = parameter_range
        self.xs, self.ts, self.ls = 100.0, period_scale, self.hi - self.lo
        self.n = base.dimension

    def unpack(self, y):
        return y[: self.n] * self.xs, y[self.n] * self.ts, y[self.n + 1] * self.ls

    def evaluate(self, y, derivatives: bool = True):
        """(residual (n,), Jacobian (n, n + 2) or None, trajectory) of phi_T(x0) - x0 in scaled units.

        The parameter column by a forward difference of the whole flow (1e-6 of the range).
        """
        x0, T, lam = self.unpack(y)
        if not T > 0.0:
            raise ConvergenceError("the shooting corrector went to a non-positive period")
        s = self.base.at(self.name, lam, checked=False)
        traj, M = flow(s, x0, T, self.settings.steps, derivatives)
        r = (traj[-1] - x0) / self.xs
        if not derivatives:
            return r, None, traj
        d = 1e-6 * self.ls
        shifted, _ = flow(self.base.at(self.name, lam + d, checked=False), x0, T, self.settings.steps, False)
        J = np.empty((self.n, self.n + 2))
        J[:, : self.n] = M - np.eye(self.n)
        J[:, self.n] = s.rhs(traj[-1]) * self.ts / self.xs
        J[:, self.n + 1] = (shifted[-1] - traj[-1]) / d * self.ls / self.xs
        return r, J, traj

    def correct(self, y_pred, phase_ref, phase_dir, normal, anchor, offset):
        """Newton on shooting + phase (phase_dir . (x0 - phase_ref) = 0) + normal . (y - anchor) = offset."""
        y = y_pred.copy()
        n = self.n
        A = None
        last = math.inf
        for _ in range(15):
            # Chord iterations: the variational equations are integrated again only when convergence slows.
            r, J, traj = self.evaluate(y, derivatives=A is None)
            if J is not None:
                A = np.vstack([J, np.append(phase_dir, [0.0, 0.0]), normal])
            F = np.concatenate([r, [phase_dir @ (y[:n] - phase_ref)], [normal @ (y - anchor) - offset]])
            try:
                dy = np.linalg.solve(A, -F)
            except np.linalg.LinAlgError:
                raise ConvergenceError("singular shooting matrix") from None
            step = float(np.linalg.norm(dy))
            if step > 0.3 * last:
                A = None
            last = step
            y = y + dy
            if not np.isfinite(y).all():
                break
            if step <= self.settings.tolerance * (1.0 + np.linalg.norm(y)):
                r, J, traj = self.evaluate(y)
                if y[n] < 0.25:
                    raise ConvergenceError("the shooting corrector collapsed the period")
                return y, J, traj
        raise ConvergenceError("shooting corrector did not converge")


def _hopf_data(system: ModulationSystem, x: np.ndarray):
    """(beta, Re v, Im v) of the eigenvalue pair closest to the imaginary axis (v normalised)."""
    w, v = np.linalg.eig(system.jacobian(x))
    cplx = np.flatnonzero(np.abs(w.imag) > 1e-9 * max(1.0, np.abs(w).max()))
    k = cplx[np.argmin(np.abs(w[cplx].real))]
    vec = v[:, k] / np.linalg.norm(v[:, k])
    return abs(float(w[k].imag)), vec.real / np.linalg.norm(vec.real), vec.imag


def continue_from_hopf(diagram: Diagram, hopf: SpecialPoint, settings: ModulatedSettings = ModulatedSettings()
                       ) -> ModulatedBranch:
    """The family of modulated responses born at ``hopf`` (a ``hopf`` point of the first-order ``diagram``)."""
    base = diagram.system
    name = diagram.parameter_name
    lo, hi = diagram.parameter_range
    s_h = base.at(name, hopf.parameter, checked=False)
    beta, re_v, _ = _hopf_data(s_h, hopf.x)
    period_h = 2.0 * math.pi / beta
    sh = _Shooting(base, name, (lo, hi), period_h, settings)
    n = sh.n
    limits = np.array([settings.escape_factor * base.plant.well_edge_ue(lab) if lab in TAILS else math.inf
                       for lab in base.labels()])
    # First orbit: along Re(v) at the Hopf point; the family's tangent there is (Re v, 0, 0).
    tangent = np.concatenate([re_v, [0.0, 0.0]])
    anchor = np.concatenate([hopf.x / sh.xs, [1.0, hopf.parameter / sh.ls]])
    eps = settings.start_amplitude_ue / sh.xs
    f_h = s_h.rhs(hopf.x + settings.start_amplitude_ue * re_v)
    y, J, traj = sh.correct(anchor + eps * tangent, hopf.x / sh.xs, f_h / max(np.linalg.norm(f_h), 1e-300),
                            tangent, anchor, eps)
    rows = []
    ds = settings.step
    end = "max_points"
    while True:
        x0, T, lam = sh.unpack(y)
        amps = base.amplitudes(traj.T)
        M = J[:, :n] + np.eye(n)
        mu = np.linalg.eigvals(M)
        mu = np.delete(mu, np.argmin(np.abs(mu - 1.0)))
        rows.append((lam, T, x0, amps.min(axis=1), amps.max(axis=1), mu))
        if len(rows) >= settings.max_points:
            break
        if (amps.max(axis=1) > limits).any():
            end = "escape"
            break
        if T > settings.max_period_factor * period_h:
            end = "period_limit"
            break
        if len(rows) > 3 and (amps.max(axis=1) - amps.min(axis=1)).max() < 0.1 * settings.start_amplitude_ue:
            end = "equilibrium"
            break
        # Tangent of the family: null vector of [J; phase row], oriented along the previous tangent.
        f0 = base.at(name, lam, checked=False).rhs(x0)
        phase_dir = f0 / max(np.linalg.norm(f0), 1e-300)
        A = np.vstack([J, np.append(phase_dir, [0.0, 0.0]), tangent])
        rhs = np.zeros(n + 2)
        rhs[-1] = 1.0
        t_new = np.linalg.solve(A, rhs)
        tangent = t_new / np.linalg.norm(t_new)
        while True:
            try:
                y_new, J_new, traj_new = sh.correct(y + ds * tangent, y[:n], phase_dir, tangent, y, ds)
                break
            except ConvergenceError:
                ds *= 0.5
                if ds < settings.step_min:
                    end = "step_too_small"
                    break
        if end == "step_too_small":
            break
        lam_new = sh.unpack(y_new)[2]
        if not lo <= lam_new <= hi:
            end = "range_end"
            break
        y, J, traj = y_new, J_new, traj_new
        ds = min(settings.step_max, 1.3 * ds)
    lam, T, x0, amin, amax, mu = (np.array(v) for v in zip(*rows))
    return ModulatedBranch(hopf=hopf, parameter_name=name, parameter=lam, period_s=T, x0=x0, envelope_min_ue=amin,
                           envelope_max_ue=amax, multipliers=mu, stable=(np.abs(mu) < 1.0).all(axis=1), end=end)


def demodulated_amplitude(t_s: np.ndarray, u: np.ndarray, omega_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude envelope of a simulated response at frequency ``omega_rad_s``: the first order's a(t).

    a(t) = 2 |<u e^{-i omega t}>| with <.> the moving mean over exactly one period 2 pi / omega (the trapezoidal
    rule on the uniform grid ``t_s``, its last segment cut at the period's fraction of a step, so that the static
    part and the harmonics average out whatever the step): the component of ``u`` at omega, as the modulation
    equations' sqrt(p^2 + q^2). A modulation at frequency nu and depth B is averaged down by sinc(nu pi / omega)
    and leaks about B nu / (2 omega) through the carrier's image at -2 omega; the mean's own error is
    O((omega dt)^2) of the non-resonant terms. Returns (window centres in s, amplitude in the units of ``u``).
    """
    t = np.asarray(t_s, dtype=float)
    dt = float(t[1] - t[0])
    n_f = 2.0 * math.pi / omega_rad_s / dt
    m = int(math.floor(n_f))
    r = n_f - m
    if m < 2 or len(t) < 2 * (m + 2):
        raise ValueError(f"demodulated_amplitude needs at least two periods of at least 2 samples, got {len(t)} "
                         f"samples at {m} per period")
    weights = np.ones(m + 2)
    weights[0] = 0.5
    weights[m] = 0.5 + r - 0.5 * r * r
    weights[m + 1] = 0.5 * r * r
    if m == n_f:
        weights[m], weights[m + 1] = 0.5, 0.0
    weights /= n_f
    z = np.asarray(u, dtype=float) * np.exp(-1j * omega_rad_s * t)
    # np.convolve flips the kernel: reverse it so that weights[j] multiplies the sample j steps into the window.
    mean = np.convolve(z, weights[::-1], mode="valid")
    centres = t[: len(mean)] + 0.5 * n_f * dt
    return centres, 2.0 * np.abs(mean)


def modulation_period_s(t_s: np.ndarray, a: np.ndarray, min_depth: float = 1e-3) -> float:
    """Period of a modulated amplitude ``a(t)`` on a uniform grid: the first autocorrelation peak.

    The lag of the first local maximum of the (unbiased) autocorrelation of a - mean(a) that reaches 0.8 x the
    largest one after its first zero (parabolic interpolation between samples) -- robust to an envelope with two
    dips per period, where crossings of the mean would halve it. NaN when the modulation's depth (max - min) is below
    ``min_depth`` x the mean amplitude (not modulated), or no period fits in half the record.
    """
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(a, dtype=float)
    d = a - float(np.mean(a))
    if np.ptp(a) <= min_depth * max(abs(float(np.mean(a))), 1e-12):
        return math.nan
    n = len(d)
    spectrum = np.fft.rfft(d, 2 * n)
    # Unbiased: each lag's sum divided by its number of products.
    r = np.fft.irfft(spectrum * np.conj(spectrum))[: n // 2] / (n - np.arange(n // 2))
    negative = np.flatnonzero(r < 0.0)
    if negative.size == 0:
        return math.nan
    lags = np.arange(negative[0], len(r) - 1)
    peaks = lags[(r[lags] >= r[lags - 1]) & (r[lags] > r[lags + 1])]
    if peaks.size == 0:
        return math.nan
    k = int(peaks[np.argmax(r[peaks] >= 0.8 * r[peaks].max())])
    y0, y1, y2 = r[k - 1], r[k], r[k + 1]
    shift = 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2) if (y0 - 2.0 * y1 + y2) != 0.0 else 0.0
    return float((k + shift) * (t[1] - t[0]))
