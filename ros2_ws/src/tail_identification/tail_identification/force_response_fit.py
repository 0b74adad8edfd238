"""Nonlinear identification of one tail with the other clamped, from an amplitude sweep (ch. 2.4.3).

Model (the plant's ODE, ``tail_model.model``, with the other tail clamped,
so the coupling k (u1 - u2) only stiffens this one)::

    u'' + 2 mu u' + W^2 u + alpha u^3 + mq u'|u'| = eta u ab(t),   ab = F cos(Omega t),   W^2 = w_i^2 + k

An amplitude sweep at fixed Omega near 2 W gives, at each step, the measured
amplitude ``a`` of the response at Omega / 2 and the excitation amplitude F;
the identification returns mu, mq (``mu_quadratic``), alpha and eta with
confidence intervals and residuals, W taken from a linear test
(:func:`tail_identification.modal.free_decay`, with its uncertainty).

Re-derivation of eqs 2.29-2.36 for this ODE
-------------------------------------------
First-order averaging with ``u = a cos(phi)``, ``phi = Omega t / 2 - gamma / 2``
(so the forcing is ``F cos(2 phi + gamma)``) and detuning ``sigma = Omega - 2 W``::

    a'       = -mu a - (4 mq W / 3 pi) a^2 + (eta F / 4 W) a sin(gamma)
    a gamma' =  sigma a - (3 alpha / 4 W) a^3 + (eta F / 2 W) a cos(gamma)

(the quadratic damping through the Fourier coefficient of sin|sin|, 4/3pi).
Nontrivial equilibria::

    F sin(gamma) = Psi a + Gamma,        Psi = 16 mq W^2 / (3 pi eta),  Gamma = 4 W mu / eta     (2.33)
    F cos(gamma) = Phi a^2 + Lambda,     Phi = 3 alpha / (2 eta),       Lambda = -2 W sigma / eta  (2.34)
    F^2 = c1 a^4 + c2 a^2 + c3 a + c4,   c1 = Phi^2, c2 = Psi^2 + 2 Phi Lambda, c3 = 2 Psi Gamma,
                                         c4 = Gamma^2 + Lambda^2                                 (2.35)

With W and Omega known, (Psi, Gamma, Phi, Lambda) and (mu, mq, alpha, eta) map one to one
(eta = -2 W sigma / Lambda, then mu = eta Gamma / 4W, mq = 3 pi eta Psi / 16 W^2, alpha = 2 eta Phi / 3).

Choices where the dissertation is silent, or that go beyond it
--------------------------------------------------------------
* **The phase is used.** The dissertation fitted amplitudes only (eq 2.36).
  Over the nontrivial branch of a sweep (a from about 90 to 130 ue with the
  identified parameters) the four terms of (2.35) are nearly collinear: fitted
  to simulated amplitudes, the four parameters come out with correlations of
  +/-1 and intervals wider than the values. The phase gamma between the
  response (at Omega / 2) and the base acceleration (at Omega) is measured as
  well (``gamma = tau - 2 beta`` from the two harmonic fits), and with it (2.33)
  and (2.34) are two separate straight lines in a and a^2: well conditioned,
  and linear -- the first-order solution is unique, with no algebraic branches.
* **Amplitudes only** (no phase, e.g. analyser data): :func:`algebraic_solutions`
  fits c1..c4 linearly (in F^2, weighted to F residuals) and solves (2.35)
  for (Phi, Psi, Gamma, Lambda) explicitly: Phi = +/-sqrt(c1); eliminating
  Psi^2 = c2 - 2 Phi Lambda and Gamma = c3 / (2 Psi) from c4 gives the cubic
  ``-8 Phi L^3 + 4 c2 L^2 + 8 c4 Phi L + c3^2 - 4 c2 c4 = 0`` in Lambda; with
  Psi = +/-sqrt(Psi^2), up to 12 real solutions. Admissible are those with
  Phi < 0 (softening, alpha < 0), Psi > 0 and Gamma > 0 (damping positive),
  and Lambda of the sign of -sigma (eta > 0). Several can remain, and they
  fit equally well, since they give the same c1..c4: on exact first-order
  data of the right tail two do, the true one and one with mu 50 times
  larger and mq 40 times smaller. As the dissertation did ("we used the
  estimated linear damping coefficient as a check"), the admissible solution
  whose mu is closest (in ratio) to a linear test's (``linear_damping_hint_per_s``,
  e.g. from :func:`tail_identification.modal.free_decay`) is chosen; without
  one, the best fit, ties (within 1e-9 of the largest F) going to the
  smallest mu (the tails are known to be very lightly damped, and the
  amplitude dependence of the damping is then carried by mq). Each rejected
  solution carries its reason.
* **Refinement on the exact ODE.** The first-order relations are off by
  0.4-2 % in F at these amplitudes (eta F / W^2 is about 0.15, not small),
  far more than the measurement scatter, so they would bias every parameter
  and put the true values outside the intervals. The estimates are refined by
  nonlinear least squares on a harmonic balance of the ODE itself
  (:class:`ParametricHarmonicBalance`: odd harmonics of Omega / 2 up to
  ``2 harmonics - 1``, alternating frequency-time evaluation of the cubic and
  quadratic-damping terms, Newton per point, exact sensitivities by implicit
  differentiation). Agreement with simulated steady states: 1e-4 in F, the
  settling scatter of a 6 s dwell.
* **Residuals** are in g: ``F cos(gamma)`` and ``F sin(gamma)`` model minus
  measured (or F alone without phase), one common variance estimated from
  them; intervals from :func:`tail_identification.estimates.least_squares_estimates`
  with the variance of W propagated (d theta / d W^2 by implicit differentiation).
* **Constraints** (damping >= 0, alpha <= 0, eta > 0) are bounds of the
  refinement; a parameter that ends on its bound is reported in
  ``constraints_active`` (its interval is then not meaningful).
* **Which points**: windows (the ``measure`` stages of the sweep) whose
  amplitude is below 20 noise standard deviations or 10 % of the sweep's
  largest are on the trivial branch and are dropped; so are windows whose
  amplitude drifts by more than ``settle_tolerance`` between their halves
  (not settled). Clipped strain (at the conditioner's full scale) is an error.
* **Acquisition filter**: if the rig's low-pass is given, each harmonic is
  divided by its complex gain (0.05 % in F at 18 Hz for the 100 Hz 2nd-order
  Butterworth; its phase lags cancel to first order in gamma = tau - 2 beta).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable

import numpy as np
from scipy import optimize

from tail_common.acquisition import LowPassConfig, LowPassFilter
from tail_common.errors import ConfigError
from tail_common.segments import Segment
from tail_common.signal_fits import harmonic_fit

from .estimates import CONFIDENCE, Estimate, least_squares_estimates
from .frf import check_not_clipped, sample_rate_hz

__all__ = [
    "PARAMETER_NAMES",
    "MeasurementWindow",
    "measurement_windows",
    "ForceResponsePoint",
    "sweep_points",
    "ParametricHarmonicBalance",
    "FirstOrderCoefficients",
    "AlgebraicSolution",
    "algebraic_solutions",
    "ForceResponseFit",
    "exclusion_reason",
    "fit_force_response",
]

#: Fitted parameters, in the order of every vector in this module.
PARAMETER_NAMES = ("linear_damping_per_s", "quadratic_damping_per_ue", "cubic_stiffness_per_s2_ue2",
                   "parametric_gain_per_s2_g")


# -- the sweep's measurements ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class MeasurementWindow:
    """One sweep step's measure stage: rig times [start_s, end_s) at the commanded excitation."""

    start_s: float
    end_s: float
    frequency_hz: float
    amplitude_g: float


def measurement_windows(segments: Iterable[Segment]) -> list[MeasurementWindow]:
    """The ``measure`` stages of a program's segments (``ExcitationProgram.segments()`` or a recording)."""
    return [MeasurementWindow(s.start_ns * 1e-9, s.end_ns * 1e-9, s.frequency_hz, s.amplitude_g)
            for s in segments if s.step is not None and s.step.stage == "measure" and s.end_ns > s.start_ns]


@dataclasses.dataclass(frozen=True)
class ForceResponsePoint:
    """One steady state of the sweep.

    ``frequency_hz`` is the excitation's (Omega / 2 pi), ``force_g`` the measured
    base-acceleration amplitude F, ``response_ue`` the amplitude a of the
    strain at Omega / 2, ``phase_rad`` gamma = tau - 2 beta (NaN if unknown),
    ``noise_ue`` the standard error of a, ``drift`` the relative change of a
    between the window's halves.
    """

    frequency_hz: float
    force_g: float
    response_ue: float
    phase_rad: float
    noise_ue: float = 0.0
    drift: float = 0.0

    @property
    def has_phase(self) -> bool:
        """True if the phase was measured."""
        return math.isfinite(self.phase_rad)


def sweep_points(t_s: np.ndarray, strain_ue: np.ndarray, base_accel_g: np.ndarray,
                 windows: Iterable[MeasurementWindow], *, full_scale_ue: float | None = None,
                 acquisition_filter: LowPassConfig | None = None,
                 min_periods: int = 10) -> list[ForceResponsePoint]:
    """Amplitude, force and phase of each measure window of a sweep.

    Raises ConfigError if a window has fewer than ``min_periods`` response
    periods of data or the strain is clipped (``full_scale_ue`` given).
    """
    t_s = np.asarray(t_s, dtype=float)
    strain_ue = np.asarray(strain_ue, dtype=float)
    base_accel_g = np.asarray(base_accel_g, dtype=float)
    fs = sample_rate_hz(t_s, "sweep record")
    if strain_ue.shape != t_s.shape or base_accel_g.shape != t_s.shape:
        raise ConfigError("sweep record: t_s, strain_ue and base_accel_g must be 1-D and of equal length")
    if not (np.all(np.isfinite(strain_ue)) and np.all(np.isfinite(base_accel_g))):
        raise ConfigError("sweep record: strain or base acceleration contains NaN or infinity")
    lowpass = LowPassFilter(acquisition_filter, fs) if acquisition_filter is not None else None
    points = []
    for w in windows:
        here = (t_s >= w.start_s) & (t_s < w.end_s)
        n = int(here.sum())
        label = f"sweep step at {w.amplitude_g:g} g, {w.frequency_hz:g} Hz ({w.start_s:g}..{w.end_s:g} s)"
        response_hz = 0.5 * w.frequency_hz
        if n / fs * response_hz < min_periods:
            raise ConfigError(f"{label}: the record holds {n / fs:.3g} s of it, {min_periods} periods at "
                              f"{response_hz:g} Hz ({min_periods / response_hz:.3g} s) are needed")
        t, u, ab = t_s[here], strain_ue[here], base_accel_g[here]
        check_not_clipped(u, full_scale_ue, f"{label}: strain")
        response = harmonic_fit(t, u, response_hz)
        force = harmonic_fit(t, ab, w.frequency_hz)
        a, beta, f_g, tau = response.amplitude, response.phase_rad, force.amplitude, force.phase_rad
        if lowpass is not None:
            g_u, g_f = lowpass.frequency_response([response_hz, w.frequency_hz])
            a, beta = a / abs(g_u), beta - float(np.angle(g_u))
            f_g, tau = f_g / abs(g_f), tau - float(np.angle(g_f))
        gamma = math.remainder(tau - 2.0 * beta, 2.0 * math.pi)
        half = n // 2
        first, second = (harmonic_fit(t[s], u[s], response_hz).amplitude for s in (slice(0, half), slice(half, n)))
        drift = abs(second - first) / max(response.amplitude, 1e-300)
        points.append(ForceResponsePoint(w.frequency_hz, f_g, a, gamma, response.residual_rms * math.sqrt(2.0 / n),
                                         drift))
    return points


# -- harmonic balance of the exact ODE --------------------------------------------------------------------
class ParametricHarmonicBalance:
    """Steady period-2 response of ``u'' + 2 mu u' + K u + alpha u^3 + mq u'|u'| = eta u F cos(Omega t)``.

    The response is ``u = a cos(phi) + sum_{k = 3, 5, ...} (c_k cos k phi + s_k sin k phi)``
    with ``phi = Omega t / 2 - gamma / 2``; the forcing is written
    ``P cos(2 phi) - Q sin(2 phi)`` with ``P = F cos(gamma)``, ``Q = F sin(gamma)``.
    For a given first-harmonic amplitude ``a`` the balance of the odd harmonics
    (``2 harmonics`` real equations) is solved for P, Q and the higher
    harmonics: F(a) is single valued, like eq 2.35. Nonlinear terms are
    evaluated on ``samples`` points per period and projected back (AFT).
    """

    def __init__(self, harmonics: int = 5, samples: int = 128):
        if harmonics < 1 or samples < 8 * harmonics:
            raise ConfigError(f"harmonic balance needs harmonics >= 1 and samples >= 8 x harmonics, got "
                              f"{harmonics}, {samples}")
        k = np.arange(1, 2 * harmonics, 2)
        phi = 2.0 * math.pi * np.arange(samples) / samples
        kp = k[None, :] * phi[:, None]
        self.basis = np.empty((samples, 2 * len(k)))
        self.basis[:, 0::2], self.basis[:, 1::2] = np.cos(kp), np.sin(kp)
        self.basis_d = np.empty_like(self.basis)  # d/dphi
        self.basis_d[:, 0::2], self.basis_d[:, 1::2] = -k * np.sin(kp), k * np.cos(kp)
        self.basis_dd = -self.basis * np.repeat(k, 2) ** 2
        self.project = 2.0 / samples * self.basis.T
        self.cos2, self.sin2 = np.cos(2.0 * phi), np.sin(2.0 * phi)

    def solve(self, a: float, stiffness: float, omega: float, theta: np.ndarray, start: np.ndarray | None = None):
        """Forcing phasor (P, Q) for amplitude ``a``, and its sensitivities.

        Parameters
        ----------
        a : first-harmonic amplitude, ue
        stiffness : K = W^2, 1/s^2
        omega : excitation frequency Omega, rad/s
        theta : (mu, mq, alpha, eta)
        start : unknowns of a previous solve, to start Newton from

        Returns
        -------
        pq : (2,) P and Q in g
        sensitivity : (2, 5) d(P, Q) / d(mu, mq, alpha, eta, K)
        unknowns : the solution vector (start of the next solve)
        """
        mu, mq, alpha, eta = theta
        w = 0.5 * omega
        n = self.basis.shape[1]
        if start is None:
            W = math.sqrt(stiffness)
            start = np.zeros(n)
            start[0] = 1.5 * alpha / eta * a * a - 2.0 * W * (omega - 2.0 * W) / eta
            start[1] = 16.0 * mq * W * W / (3.0 * math.pi * eta) * a + 4.0 * W * mu / eta
        x = start.copy()
        for _ in range(50):
            coef = np.r_[a, 0.0, x[2:]]
            u, ud = self.basis @ coef, w * (self.basis_d @ coef)
            forcing = x[0] * self.cos2 - x[1] * self.sin2
            r = w * w * (self.basis_dd @ coef) + 2.0 * mu * ud + stiffness * u + alpha * u**3 + mq * ud * np.abs(ud) \
                - eta * u * forcing
            dr_du = stiffness + 3.0 * alpha * u * u - eta * forcing
            dr_dud = 2.0 * mu + 2.0 * mq * np.abs(ud)
            jt = np.empty((len(u), n))
            jt[:, 0], jt[:, 1] = -eta * u * self.cos2, eta * u * self.sin2
            jt[:, 2:] = (w * w * self.basis_dd[:, 2:] + (dr_dud * w)[:, None] * self.basis_d[:, 2:]
                         + dr_du[:, None] * self.basis[:, 2:])
            jacobian = self.project @ jt
            step = np.linalg.solve(jacobian, -(self.project @ r))
            x += step
            if np.max(np.abs(step[:2])) <= 1e-13 * (1.0 + abs(x[0]) + abs(x[1])):
                break
        else:
            raise ConfigError(f"harmonic balance did not converge at a = {a:.4g} ue (parameters {theta})")
        coef = np.r_[a, 0.0, x[2:]]
        u, ud = self.basis @ coef, w * (self.basis_d @ coef)
        forcing = x[0] * self.cos2 - x[1] * self.sin2
        d_residual = self.project @ np.column_stack([2.0 * ud, ud * np.abs(ud), u**3, -u * forcing, u])
        sensitivity = np.linalg.solve(jacobian, -d_residual)[:2]
        return x[:2].copy(), sensitivity, x


# -- first-order solutions ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class FirstOrderCoefficients:
    """(Psi, Gamma, Phi, Lambda) of eqs 2.33-2.34 and the parameters they give with W and Omega known."""

    psi: float
    gamma: float
    phi: float
    lam: float

    @classmethod
    def from_parameters(cls, theta: np.ndarray, natural_frequency_rad_s: float,
                        omega_rad_s: float) -> "FirstOrderCoefficients":
        """Coefficients of (mu, mq, alpha, eta) at W and Omega (the inverse of :meth:`parameters`)."""
        mu, mq, alpha, eta = theta
        W = natural_frequency_rad_s
        return cls(16.0 * mq * W * W / (3.0 * math.pi * eta), 4.0 * W * mu / eta, 1.5 * alpha / eta,
                   -2.0 * W * (omega_rad_s - 2.0 * W) / eta)

    def parameters(self, natural_frequency_rad_s: float, omega_rad_s: float) -> np.ndarray:
        """(mu, mq, alpha, eta) for these coefficients."""
        W = natural_frequency_rad_s
        eta = -2.0 * W * (omega_rad_s - 2.0 * W) / self.lam
        return np.array([eta * self.gamma / (4.0 * W), 3.0 * math.pi * eta * self.psi / (16.0 * W * W),
                         2.0 * eta * self.phi / 3.0, eta])

    def force_g(self, a: np.ndarray) -> np.ndarray:
        """F(a) of eq 2.35."""
        return np.hypot(self.psi * a + self.gamma, self.phi * a * a + self.lam)


@dataclasses.dataclass(frozen=True)
class AlgebraicSolution:
    """One real solution of eq 2.35 for given c1..c4; ``reason`` says why it is rejected (empty: admissible)."""

    coefficients: FirstOrderCoefficients
    rms_residual_g: float
    reason: str


def algebraic_solutions(force_g: np.ndarray, response_ue: np.ndarray, natural_frequency_hz: float,
                        frequency_hz: float, linear_damping_hint_per_s: float | None = None,
                        ) -> tuple[np.ndarray, list[AlgebraicSolution]]:
    """The dissertation's amplitude-only route: c1..c4 of eq 2.35, then every real (Phi, Psi, Gamma, Lambda).

    Returns ``(c, solutions)``, the admissible ones first, the chosen one at
    index 0; see the module docstring for the algebra and the rules.
    """
    f = np.asarray(force_g, dtype=float)
    a = np.asarray(response_ue, dtype=float)
    sigma = 2.0 * math.pi * (frequency_hz - 2.0 * natural_frequency_hz)
    # F^2 = c1 a^4 + c2 a^2 + c3 a + c4, weighted by 1 / 2F so that the residuals approximate those in F.
    design = np.column_stack([a**4, a**2, a, np.ones_like(a)]) / (2.0 * f)[:, None]
    scale = np.max(np.abs(design), axis=0)
    c, *_ = np.linalg.lstsq(design / scale, f * f / (2.0 * f), rcond=None)
    c = c / scale
    c1, c2, c3, c4 = c
    out = []
    for phi in (-math.sqrt(c1), math.sqrt(c1)) if c1 > 0.0 else ():
        for lam in np.roots([-8.0 * phi, 4.0 * c2, 8.0 * c4 * phi, c3 * c3 - 4.0 * c2 * c4]):
            if abs(lam.imag) > 1e-9 * abs(lam):
                continue
            lam = float(lam.real)
            psi2 = c2 - 2.0 * phi * lam
            if not psi2 > 0.0:
                continue
            for psi in (math.sqrt(psi2), -math.sqrt(psi2)):
                coefficients = FirstOrderCoefficients(psi, c3 / (2.0 * psi), phi, lam)
                reasons = []
                if not phi < 0.0:
                    reasons.append("Phi > 0: hardening (alpha > 0), the tails soften")
                if not psi > 0.0:
                    reasons.append("Psi < 0: negative quadratic damping")
                if not coefficients.gamma > 0.0:
                    reasons.append("Gamma < 0: negative linear damping")
                if not lam * -sigma > 0.0:
                    reasons.append("Lambda has the sign of sigma: negative parametric gain eta")
                rms = float(np.sqrt(np.mean((coefficients.force_g(a) - f) ** 2)))
                out.append(AlgebraicSolution(coefficients, rms, "; ".join(reasons)))
    W, omega = 2.0 * math.pi * natural_frequency_hz, 2.0 * math.pi * frequency_hz
    tie = 1e-9 * float(np.max(f))

    def rank(s: AlgebraicSolution):
        mu = s.coefficients.parameters(W, omega)[0]
        if linear_damping_hint_per_s is not None and mu > 0.0:
            return (bool(s.reason), abs(math.log(mu / linear_damping_hint_per_s)))
        return (bool(s.reason), round(s.rms_residual_g / tie), mu)

    out.sort(key=rank)
    return c, out


def _phase_resolved_first_order(points: list[ForceResponsePoint]) -> FirstOrderCoefficients:
    """(2.33) and (2.34) as two straight lines: F sin(gamma) vs a and F cos(gamma) vs a^2."""
    a = np.array([p.response_ue for p in points])
    f = np.array([p.force_g for p in points])
    g = np.array([p.phase_rad for p in points])
    psi, gamma = np.polyfit(a, f * np.sin(g), 1)
    phi, lam = np.polyfit(a * a, f * np.cos(g), 1)
    return FirstOrderCoefficients(float(psi), float(gamma), float(phi), float(lam))


# -- the fit -----------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ForceResponseFit:
    """Result of :func:`fit_force_response`.

    Attributes
    ----------
    linear_damping_per_s, quadratic_damping_per_ue, cubic_stiffness_per_s2_ue2, parametric_gain_per_s2_g :
        mu, mq, alpha, eta with their confidence intervals (the W uncertainty included)
    correlation : (4, 4) correlation matrix of the four, in PARAMETER_NAMES order
    covariance : (4, 4) their covariance (the W uncertainty included)
    stiffness_sensitivity : (4,) d theta / d W^2 of the fitted parameters (how they move with the W given),
        for a joint covariance with W^2: cov(theta, W^2) = stiffness_sensitivity var(W^2)
    residuals_g : model minus measured, (F cos gamma, F sin gamma) per point, or F per point without phase
    points : the points fitted
    excluded : (point, reason) of those left out
    first_order : the first-order (multiple-scales) estimate the refinement started from
    algebraic : every algebraic solution of eq 2.35 (amplitude-only route; empty with phase)
    used_phase : True if the phase was fitted
    constraints_active : parameters that ended on a sign constraint
    """

    linear_damping_per_s: Estimate
    quadratic_damping_per_ue: Estimate
    cubic_stiffness_per_s2_ue2: Estimate
    parametric_gain_per_s2_g: Estimate
    correlation: np.ndarray
    covariance: np.ndarray
    stiffness_sensitivity: np.ndarray
    residuals_g: np.ndarray
    points: tuple[ForceResponsePoint, ...]
    excluded: tuple[tuple[ForceResponsePoint, str], ...]
    first_order: np.ndarray
    algebraic: tuple[AlgebraicSolution, ...]
    used_phase: bool
    constraints_active: tuple[str, ...]

    @property
    def estimates(self) -> dict[str, Estimate]:
        """The four estimates by PARAMETER_NAMES."""
        return {name: getattr(self, name) for name in PARAMETER_NAMES}


def exclusion_reason(amplitude_ue: float, noise_ue: float, largest_ue: float, drift: float, force_g: float,
                     settle_tolerance: float) -> str | None:
    """Why a sweep window is not a usable steady state (None if it is): trivial, unsettled or unexcited.

    Trivial: below 20 noise standard deviations or 10 % of the sweep's largest response; unsettled: the
    amplitude drifts by more than ``settle_tolerance`` (relative) within the window.
    """
    if not (amplitude_ue > 20.0 * noise_ue and amplitude_ue > 0.1 * largest_ue):
        return "trivial response (below 20 noise standard deviations or 10 % of the largest)"
    if drift > settle_tolerance:
        return f"not settled: the amplitude changes by {100 * drift:.2g} % within the window"
    if not force_g > 0.0:
        return "no excitation measured"
    return None


def _select_points(points: list[ForceResponsePoint], settle_tolerance: float):
    if not points:
        raise ConfigError("the sweep has no measurement windows; record an amplitude_sweep program's measure stages")
    largest = max(points, key=lambda p: p.response_ue)
    used, excluded = [], []
    for p in points:
        reason = exclusion_reason(p.response_ue, p.noise_ue, largest.response_ue, p.drift, p.force_g,
                                  settle_tolerance)
        (excluded.append((p, reason)) if reason else used.append(p))
    if not used and all(r.startswith("trivial") for _, r in excluded):
        raise ConfigError("the sweep has no nontrivial response: the largest amplitude is "
                          f"{largest.response_ue:.3g} ue "
                          f"at {largest.force_g:.3g} g (noise {largest.noise_ue:.2g} ue): the tail stayed on the "
                          "trivial branch; sweep to higher amplitude, nearer twice the natural frequency, or start "
                          "the tail on the nontrivial branch (pluck it at the top of a downward sweep)")
    frequencies = {p.frequency_hz for p in used}
    if len(frequencies) > 1:
        raise ConfigError(f"the points span several excitation frequencies {sorted(frequencies)}; fit one fixed-"
                          "frequency sweep at a time")
    return used, excluded


def fit_force_response(points: Iterable[ForceResponsePoint], natural_frequency_hz: float, *,
                       natural_frequency_std_hz: float = 0.0, use_phase: bool = True,
                       linear_damping_hint_per_s: float | None = None, harmonics: int = 5,
                       settle_tolerance: float = 2e-3, confidence: float = CONFIDENCE) -> ForceResponseFit:
    """Fit mu, mq, alpha and eta of a clamped tail to an amplitude sweep; see the module docstring.

    Parameters
    ----------
    points : from :func:`sweep_points` (one excitation frequency)
    natural_frequency_hz : W / 2 pi of the clamped tail, undamped, at zero amplitude
        (``FreeDecay.natural_frequency_hz``)
    natural_frequency_std_hz : its standard error, propagated into the intervals
    use_phase : fit F cos(gamma), F sin(gamma) (True, needs every point's phase) or F alone
    linear_damping_hint_per_s : mu of a linear test, to choose among the algebraic solutions (amplitudes only)
    harmonics : odd harmonics of the harmonic balance
    settle_tolerance : largest relative amplitude drift within a window

    Raises
    ------
    ConfigError
        no nontrivial or too few usable points, no admissible first-order
        solution, or a fit the data cannot determine.
    """
    points = list(points)
    used, excluded = _select_points(points, settle_tolerance)
    if not natural_frequency_hz > 0.0 or not natural_frequency_std_hz >= 0.0:
        raise ConfigError(f"natural_frequency_hz = {natural_frequency_hz!r} must be > 0 and its std >= 0")
    use_phase = use_phase and all(p.has_phase for p in used)
    needed = 4 if use_phase else 6
    if len(used) < needed:
        raise ConfigError(f"the sweep has {len(used)} usable nontrivial steady states ({len(excluded)} excluded: "
                          + "; ".join(sorted({r.split(':')[0] for _, r in excluded})) + f"); at least {needed} are "
                          "needed: add sweep steps on the nontrivial branch or lengthen the settle time")
    W = 2.0 * math.pi * natural_frequency_hz
    omega = 2.0 * math.pi * used[0].frequency_hz
    a = np.array([p.response_ue for p in used])
    f = np.array([p.force_g for p in used])
    algebraic: list[AlgebraicSolution] = []
    if use_phase:
        first = _phase_resolved_first_order(used)
        if not (first.phi < 0.0 and first.psi > 0.0 and first.lam * -(omega - 2.0 * W) > 0.0):
            raise ConfigError(f"the sweep's first-order fit violates the sign constraints (Phi = {first.phi:.3g}, "
                              f"Psi = {first.psi:.3g}, Lambda = {first.lam:.3g}); check natural_frequency_hz "
                              "and that the points are one tail's parametric response")
    else:
        c_fit, algebraic = algebraic_solutions(f, a, natural_frequency_hz, used[0].frequency_hz,
                                               linear_damping_hint_per_s)
        admissible = [s for s in algebraic if not s.reason]
        if not admissible:
            raise ConfigError(f"the amplitudes alone do not determine the parameters: eq 2.35 fitted to them gives "
                              f"c1..c4 = {', '.join(f'{x:.3g}' for x in c_fit)} with no solution satisfying the sign "
                              f"constraints ({len(algebraic)} real ones"
                              + "".join(f"; {r}" for r in sorted({s.reason for s in algebraic})) + "); "
                              "fit with the measured phase (use_phase=True)")
        first = admissible[0].coefficients
    start = first.parameters(W, omega)
    # A first-order damping at or below zero (its intercept is short-lever) still starts the refinement inside.
    start[:2] = np.maximum(start[:2], [1e-6 * W, 1e-9])
    scale = np.abs(start)
    hb = ParametricHarmonicBalance(harmonics)
    warm: list[np.ndarray | None] = [None] * len(used)
    measured = np.column_stack([f * np.cos([p.phase_rad for p in used]), f * np.sin([p.phase_rad for p in used])]) \
        if use_phase else f

    def model(theta: np.ndarray, stiffness: float):
        values, sens = [], []
        for i, ai in enumerate(used):
            pq, s, warm[i] = hb.solve(ai.response_ue, stiffness, omega, theta, warm[i])
            if use_phase:
                values.append(pq)
                sens.append(s)
            else:
                force = math.hypot(*pq)
                values.append([force])
                sens.append((pq @ s / force)[None, :])
        return np.concatenate(values), np.concatenate(sens)

    def residual(x):
        return model(x * scale, W * W)[0] - measured.ravel()

    def jacobian(x):
        return model(x * scale, W * W)[1][:, :4] * scale

    lower = np.array([0.0, 0.0, -np.inf, 1e-9 * scale[3]]) / scale
    upper = np.array([np.inf, np.inf, 0.0, np.inf])
    result = optimize.least_squares(residual, start / scale, jac=jacobian, bounds=(lower, upper), method="trf",
                                    xtol=1e-13, ftol=1e-13, gtol=1e-13, max_nfev=200)
    theta = result.x * scale
    _, sens = model(theta, W * W)
    j_theta, j_stiffness = sens[:, :4], sens[:, 4]
    # Propagate var(W^2): d theta / d K = -(J^T J)^-1 J^T dr/dK.
    d_theta = -np.linalg.lstsq(j_theta, j_stiffness, rcond=None)[0]
    var_stiffness = (2.0 * W * 2.0 * math.pi * natural_frequency_std_hz) ** 2
    estimates, covariance = least_squares_estimates(theta, j_theta, result.fun, confidence=confidence,
                                                    extra_covariance=np.outer(d_theta, d_theta) * var_stiffness)
    std = np.sqrt(np.diag(covariance))
    active = tuple(name for name, x, lo, hi in zip(PARAMETER_NAMES, result.x, lower, upper)
                   if x <= lo * (1 + 1e-9) + 1e-12 or x >= hi)
    residuals = result.fun.reshape(-1, 2) if use_phase else result.fun
    return ForceResponseFit(*estimates, covariance / np.outer(std, std), covariance, d_theta, residuals, tuple(used),
                            tuple(excluded), start, tuple(algebraic), use_phase, active)
