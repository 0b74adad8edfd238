"""The coupling k of the two tails, from a coupled force-response (or frequency-response) sweep (ch. 2.5).

The dissertation found k by trial and error: it guessed k, traced the
modulation equations' force-response curves and compared them by eye with
the measured ones. Here k is the least-squares solution of that comparison,
with a confidence interval.

Model (the plant's ODE, ``tail_model.model``, both tails free), written
with each tail's *clamped* stiffness ``K_i = W_i^2 = w_i^2 + k``, which the
clamped-tail tests measure directly (:func:`tail_identification.modal.free_decay`
gives ``W_i``, :func:`tail_identification.force_response_fit.fit_force_response`
gives mu_i, mq_i, alpha_i, eta_i)::

    u_i'' + 2 mu_i u_i' + K_i u_i + alpha_i u_i^3 + mq_i u_i'|u_i'| - k u_j = eta_i u_i F cos(Omega t + tau)

In this form k appears only in the coupling term ``-k u_j``: the clamped tests
fix everything else, the coupled sweep measures k, and the ODE's natural
frequencies follow as ``w_i = sqrt(K_i - k)`` (:class:`CouplingFit`).

Data
----
Each ``measure`` window of the sweep gives the measured excitation amplitude F
(g) and the first harmonic of both tails at Omega / 2, as complex amplitudes
in the excitation's frame: ``u_i ~ Re(A_i exp(i phi))`` with
``phi = Omega t / 2 + tau / 2`` (so the forcing is ``F cos 2 phi``).
Amplitudes, phases gamma_i = tau - 2 beta_i, clipping, the acquisition filter's
correction and the settling check come from
:func:`tail_identification.force_response_fit.sweep_points` (one tail at a
time); the sign of ``A_2`` relative to ``A_1``, which gamma_2 / 2 leaves open
(in phase or out of phase), from the tails' measured phase difference.
Both tails' A_i change sign together under ``phi -> phi + pi`` (one
excitation period), a symmetry of the model.

Method (choices where the dissertation is silent)
------------------------------------------
1. **First order, closed form** (a start): the modulation equations
   (:class:`tail_analysis.modulation.ModulationSystem`) at the measured
   state are affine in k with the clamped frequencies held, ``g(B) + k c B_j``;
   their equation error is least squares in k.
2. **First order, output error** (the analysis module's curves): for each
   trial k, each point's equilibrium of the modulation equations is found by
   Newton from the measured state (the branch the tails are on: several
   coexist), and k minimises the distance between the model's and the measured
   amplitudes ``A_i`` over the sweep (:attr:`CouplingFit.first_order`).
3. **Full ODE** (the estimate): the same fit on the exact periodic orbits of
   the ODE, by a two-tail harmonic balance (:class:`CoupledHarmonicBalance`,
   odd harmonics of Omega / 2 to the 9th; the single-tail balance of
   :mod:`~tail_identification.force_response_fit` extended to the coupling).
   First-order theory is 0.1-1.5 % off in amplitude at these levels
   (README, "Theory against long-time simulation"), and the amplitude of the
   driven tail is about proportional to k, so first-order bias in k is of the
   same order -- larger than the statistical uncertainty of a clean sweep,
   which would put the truth outside the interval (quantified in
   ``tests/test_coupling.py`` and the README).
* **Residuals** are ``Re``/``Im`` of model minus measured A_i, in ue, both
   tails, one common variance estimated from them.
* **Uncertainty**: ``s^2 (J^T J)^-1`` plus the propagated covariance of the
   clamped-tail inputs (d k / d theta by implicit differentiation of the
   balance and of the least-squares condition); the interval is Student's t.
   Without the propagation the interval would ignore that k absorbs any error
   of the clamped parameters.
* **Which points**: windows whose larger tail is below 20 noise standard
   deviations or 10 % of the sweep's largest response are trivial; a window
   whose larger tail drifts by more than ``settle_tolerance`` is unsettled.
   The smaller tail is not tested for drift: a driven tail far from its own
   resonance carries a slowly decaying free oscillation at its own frequency,
   which the fit at Omega / 2 rejects but the half-window drift does not.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Sequence

import numpy as np
from scipy import optimize

from tail_analysis.equilibria import newton
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_common.acquisition import LowPassConfig
from tail_common.errors import ConfigError, ConvergenceError
from tail_common.parameters import TAILS, PlantParameters, TailParameters
from tail_common.signal_fits import harmonic_fit

from .estimates import CONFIDENCE, Estimate, delta_method_estimate, least_squares_estimates
from .force_response_fit import (
    PARAMETER_NAMES,
    ForceResponseFit,
    MeasurementWindow,
    ParametricHarmonicBalance,
    exclusion_reason,
    sweep_points,
)
from .modal import FreeDecay

__all__ = [
    "TAIL_INPUTS",
    "ClampedTailModel",
    "CoupledPoint",
    "coupled_sweep_points",
    "CoupledHarmonicBalance",
    "CouplingFit",
    "fit_coupling",
]

#: The clamped-tail quantities a :class:`ClampedTailModel` holds, in order: PARAMETER_NAMES and K = W^2.
TAIL_INPUTS = PARAMETER_NAMES + ("clamped_stiffness_per_s2",)


@dataclasses.dataclass(frozen=True)
class ClampedTailModel:
    """One tail as the clamped tests identified it: ``values`` in :data:`TAIL_INPUTS` order, ``covariance`` (5, 5).

    ``values`` = (mu 1/s, mq 1/ue, alpha 1/(s^2 ue^2), eta 1/(s^2 g), K = W^2 1/s^2).
    """

    values: np.ndarray
    covariance: np.ndarray

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=float)
        covariance = np.asarray(self.covariance, dtype=float)
        if values.shape != (5,) or covariance.shape != (5, 5) or not np.all(np.isfinite(values)) \
                or not np.all(np.isfinite(covariance)):
            raise ConfigError("a tail model needs 5 finite values (mu, mq, alpha, eta, W^2) and a finite 5 x 5 "
                              "covariance")
        if not (values[4] > 0.0 and values[3] > 0.0):
            raise ConfigError(f"a tail model needs W^2 > 0 and eta > 0, got {values[4]:.4g} and {values[3]:.4g}")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "covariance", covariance)

    @property
    def clamped_frequency_hz(self) -> float:
        """W / 2 pi, Hz."""
        return math.sqrt(self.values[4]) / (2.0 * math.pi)

    @classmethod
    def from_fits(cls, decay: FreeDecay, sweep: ForceResponseFit) -> "ClampedTailModel":
        """From a free decay (W) and the amplitude sweep fitted with that W (mu, mq, alpha, eta).

        The sweep's estimates depend on the W it was given; their joint covariance
        with ``K = W^2`` is ``cov(theta, K) = (d theta / d K) var(K)``
        (``ForceResponseFit.stiffness_sensitivity``).
        """
        w = 2.0 * math.pi * decay.natural_frequency_hz.value
        var_k = (2.0 * w * 2.0 * math.pi * decay.natural_frequency_hz.std) ** 2
        values = np.r_[[sweep.estimates[n].value for n in PARAMETER_NAMES], w * w]
        covariance = np.zeros((5, 5))
        covariance[:4, :4] = sweep.covariance
        covariance[:4, 4] = covariance[4, :4] = sweep.stiffness_sensitivity * var_k
        covariance[4, 4] = var_k
        return cls(values, covariance)

    @classmethod
    def from_parameters(cls, params: PlantParameters, tail: str) -> "ClampedTailModel":
        """The exact clamped-tail model of ``tail`` (zero covariance): a reference for tests and designs."""
        p = params.tail(tail)
        w = 2.0 * math.pi * params.clamped_frequency_hz(tail)
        return cls(np.array([p.linear_damping_per_s, p.quadratic_damping_per_ue, p.cubic_stiffness_per_s2_ue2,
                             p.parametric_gain_per_s2_g, w * w]), np.zeros((5, 5)))


def _plant(models: Sequence[ClampedTailModel], k: float, base: PlantParameters | None = None) -> PlantParameters:
    """PlantParameters with these clamped-tail models and coupling k (w_i = sqrt(K_i - k))."""
    from tail_common.parameters import load_plant_parameters

    base = base or load_plant_parameters()
    tails = {}
    for name, m in zip(TAILS, models):
        mu, mq, alpha, eta, stiffness = m.values
        tails[name] = TailParameters(math.sqrt(stiffness - k) / (2.0 * math.pi), mu, mq, alpha, eta,
                                     base.tail(name).actuator_gain_ue_per_s2_v)
    return PlantParameters(tails["right"], tails["left"], k, base.exciter_force_ue_per_s2_per_g)


# -- the data -----------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CoupledPoint:
    """One steady state of a coupled sweep.

    ``amplitude_ue`` (2,) complex: A_i with ``u_i ~ Re(A_i exp(i phi))``, ``phi = Omega t / 2 + tau / 2``
    (filter-corrected); ``noise_ue`` (2,) the standard error of |A_i|; ``drift`` (2,) the relative
    change of |A_i| between the window's halves.
    """

    frequency_hz: float
    force_g: float
    amplitude_ue: np.ndarray
    noise_ue: np.ndarray
    drift: np.ndarray

    @property
    def dominant(self) -> int:
        """Index of the tail with the larger response."""
        return int(np.argmax(np.abs(self.amplitude_ue)))


def coupled_sweep_points(t_s: np.ndarray, strain_ue: np.ndarray, base_accel_g: np.ndarray,
                         windows: Iterable[MeasurementWindow], *, full_scale_ue: float | None = None,
                         acquisition_filter: LowPassConfig | None = None,
                         min_periods: int = 10) -> list[CoupledPoint]:
    """Both tails' complex amplitudes at Omega / 2 in each measure window (module docstring).

    ``strain_ue`` is (n, 2), columns (right, left). ConfigError as
    :func:`~tail_identification.force_response_fit.sweep_points` (too short, clipped, not finite).
    """
    strain_ue = np.asarray(strain_ue, dtype=float)
    if strain_ue.ndim != 2 or strain_ue.shape[1] != 2:
        raise ConfigError(f"a coupled sweep needs both tails' strain, shape (n, 2); got {strain_ue.shape}")
    windows = list(windows)
    per_tail = [sweep_points(t_s, strain_ue[:, i], base_accel_g, windows, full_scale_ue=full_scale_ue,
                             acquisition_filter=acquisition_filter, min_periods=min_periods) for i in range(2)]
    t_s = np.asarray(t_s, dtype=float)
    out = []
    for w, right, left in zip(windows, *per_tail):
        here = (t_s >= w.start_s) & (t_s < w.end_s)
        fits = [harmonic_fit(t_s[here], strain_ue[here, i], 0.5 * w.frequency_hz) for i in range(2)]
        # A_i = +/- a_i exp(-i gamma_i / 2); the measured phase difference beta_2 - beta_1 fixes A_2's sign
        # (the acquisition filter delays both tails alike, so it cancels here).
        a1 = right.response_ue * np.exp(-0.5j * right.phase_rad)
        a2 = left.response_ue * np.exp(-0.5j * left.phase_rad)
        measured = fits[1].phase_rad - fits[0].phase_rad
        if math.cos(float(np.angle(a2 / a1)) - measured) < 0.0:
            a2 = -a2
        out.append(CoupledPoint(w.frequency_hz, right.force_g, np.array([a1, a2]),
                                np.array([right.noise_ue, left.noise_ue]), np.array([right.drift, left.drift])))
    return out


# -- the full ODE: harmonic balance of both tails ------------------------------------------------------
class CoupledHarmonicBalance:
    """Steady period-2 response of both coupled tails (module docstring), by harmonic balance.

    Each tail is ``u_i = sum_{k odd} (c_ik cos k phi + s_ik sin k phi)`` with
    ``phi = Omega t / 2 + tau / 2``; the odd harmonics are closed under the cubic,
    quadratic-damping, coupling and parametric terms. The residual of each
    tail's equation is projected on the same harmonics (alternating
    frequency-time, the basis of :class:`~tail_identification.force_response_fit.ParametricHarmonicBalance`),
    and the ``4 harmonics`` unknowns are solved by Newton for given F, Omega and
    parameters. ``theta`` is (2, 5): each tail's (mu, mq, alpha, eta, K).
    """

    def __init__(self, harmonics: int = 5, samples: int = 128):
        self._hb = ParametricHarmonicBalance(harmonics, samples)
        self.n = 2 * harmonics  # unknowns per tail

    def first_harmonics(self, x: np.ndarray) -> np.ndarray:
        """(c_11, s_11, c_21, s_21): both tails' first-harmonic coefficients of a solution vector."""
        return np.r_[x[0:2], x[self.n:self.n + 2]]

    def _evaluate(self, x: np.ndarray, force_g: float, omega: float, theta: np.ndarray, k: float):
        hb, n = self._hb, self.n
        w = 0.5 * omega
        residual = np.empty(2 * n)
        jacobian = np.zeros((2 * n, 2 * n))
        columns = []
        u_all = [hb.basis @ x[i * n:(i + 1) * n] for i in range(2)]
        for i in range(2):
            mu, mq, alpha, eta, stiffness = theta[i]
            c = x[i * n:(i + 1) * n]
            u, u_phi = u_all[i], hb.basis_d @ c
            u_j = u_all[1 - i]
            pump = force_g * hb.cos2
            r = (w * w * (hb.basis_dd @ c) + 2.0 * mu * w * u_phi + stiffness * u + alpha * u**3
                 + mq * w * w * u_phi * np.abs(u_phi) - k * u_j - eta * pump * u)
            rows = slice(i * n, (i + 1) * n)
            residual[rows] = hb.project @ r
            d_u = stiffness + 3.0 * alpha * u * u - eta * pump
            d_uphi = 2.0 * mu * w + 2.0 * mq * w * w * np.abs(u_phi)
            jacobian[rows, rows] = hb.project @ (w * w * hb.basis_dd + d_uphi[:, None] * hb.basis_d
                                                 + d_u[:, None] * hb.basis)
            jacobian[rows, (1 - i) * n:(2 - i) * n] = -k * np.eye(n)
            columns.append(hb.project @ np.column_stack([2.0 * w * u_phi, w * w * u_phi * np.abs(u_phi), u**3,
                                                         -pump * u, u]))
        return residual, jacobian, columns, u_all

    def solve(self, force_g: float, omega: float, theta: np.ndarray, k: float, start: np.ndarray):
        """Periodic orbit near ``start`` (a solution vector, e.g. from :meth:`start_vector`).

        Returns ``(x, sensitivity)``: the solution and d(first harmonics) / d(theta_right, theta_left, k),
        shape (4, 11). Raises :class:`~tail_common.errors.ConvergenceError`.
        """
        x = np.array(start, dtype=float)
        scale = 1.0 + float(np.max(np.abs(x)))
        for _ in range(60):
            r, jacobian, _, _ = self._evaluate(x, force_g, omega, theta, k)
            try:
                step = np.linalg.solve(jacobian, -r)
            except np.linalg.LinAlgError:
                raise ConvergenceError("singular harmonic balance") from None
            x += step
            if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e3 * scale:
                raise ConvergenceError("the harmonic balance diverged")
            if np.max(np.abs(step)) <= 1e-11 * scale:
                break
        else:
            raise ConvergenceError("the harmonic balance did not converge in 60 Newton steps")
        _, jacobian, columns, u_all = self._evaluate(x, force_g, omega, theta, k)
        d_residual = np.zeros((2 * self.n, 11))
        for i in range(2):
            d_residual[i * self.n:(i + 1) * self.n, 5 * i:5 * i + 5] = columns[i]
            d_residual[i * self.n:(i + 1) * self.n, 10] = -(self._hb.project @ u_all[1 - i])
        sensitivity = np.linalg.solve(jacobian, -d_residual)
        return x, np.r_[sensitivity[0:2], sensitivity[self.n:self.n + 2]]

    def start_vector(self, first_harmonics: np.ndarray) -> np.ndarray:
        """A solution vector with these first harmonics (c_11, s_11, c_21, s_21) and no higher ones."""
        x = np.zeros(2 * self.n)
        x[0:2], x[self.n:self.n + 2] = first_harmonics[0:2], first_harmonics[2:4]
        return x


def _real(a: np.ndarray) -> np.ndarray:
    """(c_1, s_1, c_2, s_2) of complex amplitudes A = c - i s (u = c cos phi + s sin phi)."""
    return np.array([a[0].real, -a[0].imag, a[1].real, -a[1].imag])


# -- the fit ------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CouplingFit:
    """Result of :func:`fit_coupling`.

    Attributes
    ----------
    coupling_per_s2 : k, full-ODE fit (statistical and propagated input uncertainty)
    natural_frequency_hz : tail -> the ODE's ``w_i / 2 pi = sqrt(K_i - k) / 2 pi``
    clamped_frequency_hz : tail -> ``W_i / 2 pi``, the input from the clamped tests (one tail ringing alone)
    coupled_mode_frequency_hz : the two linear modes with both tails free, ``sqrt(eig [[K_1, -k], [-k, K_2]])
        / 2 pi`` (what a hammer test of the free pair measures), ascending
    first_order : k from the modulation equations' equilibria (output error; statistical interval only)
    first_order_closed_form : k from the modulation equations' equation error at the measured states
    residuals_ue : (n, 4) full-ODE model minus measured (Re, Im of A_right, Re, Im of A_left)
    input_variance_fraction : share of var(k) that comes from the clamped-tail inputs
    points, excluded : points fitted; (point, reason) of those left out
    """

    coupling_per_s2: Estimate
    natural_frequency_hz: dict
    clamped_frequency_hz: dict
    coupled_mode_frequency_hz: tuple
    first_order: Estimate
    first_order_closed_form: float
    residuals_ue: np.ndarray
    input_variance_fraction: float
    points: tuple
    excluded: tuple


def _select(points: list[CoupledPoint], settle_tolerance: float) -> tuple[list, list]:
    if not points:
        raise ConfigError("the coupled sweep has no measurement windows; record an amplitude or frequency sweep's "
                          "measure stages")
    size = [float(np.max(np.abs(p.amplitude_ue))) for p in points]
    largest = max(size)
    used, excluded = [], []
    for p, a in zip(points, size):
        d = p.dominant
        reason = exclusion_reason(a, p.noise_ue[d], largest, p.drift[d], p.force_g, settle_tolerance)
        (excluded.append((p, reason)) if reason else used.append(p))
    if not used and all(r.startswith("trivial") for _, r in excluded):
        best = points[int(np.argmax(size))]
        raise ConfigError(f"the coupled sweep has no nontrivial response: the largest amplitude is {largest:.3g} ue at "
                          f"{best.force_g:.3g} g, {best.frequency_hz:g} Hz (noise {best.noise_ue.max():.2g} ue): the "
                          "tails stayed on the trivial branch; start them on a nontrivial response (pluck) or sweep "
                          "to higher amplitude")
    if len(used) < 3:
        raise ConfigError(f"the coupled sweep has {len(used)} usable nontrivial steady states ({len(excluded)} "
                          "excluded: " + "; ".join(sorted({r.split(':')[0] for _, r in excluded}))
                          + "); at least 3 are needed")
    return used, excluded


def _first_order(used: list[CoupledPoint], models: Sequence[ClampedTailModel], k_max: float, confidence: float):
    """k from the modulation equations: closed-form equation error, then output error (module docstring)."""
    measured = [_real(p.amplitude_ue) for p in used]

    def system(p: CoupledPoint, k: float) -> ModulationSystem:
        return ModulationSystem(_plant(models, k), CaseConfig(case="parametric", amplitude_g=p.force_g,
                                                              frequency_hz=p.frequency_hz))

    # The equations are affine in k with K_i held: f(x; k) = f(x; 0) + k (f(x; 1) - f(x; 0)).
    f0 = np.concatenate([system(p, 0.0).rhs(x) for p, x in zip(used, measured)])
    f1 = np.concatenate([system(p, 1.0).rhs(x) for p, x in zip(used, measured)]) - f0
    closed = float(-(f1 @ f0) / (f1 @ f1))
    start = min(max(closed, 1e-3 * k_max), 0.9 * k_max)
    warm = list(measured)

    def residual(z: np.ndarray) -> np.ndarray:
        out = []
        for i, p in enumerate(used):
            s = system(p, float(z[0]) * start)
            try:
                warm[i] = newton(s.rhs, s.jacobian, warm[i], scale=max(1.0, float(np.max(np.abs(warm[i])))))
            except ConvergenceError:
                warm[i] = newton(s.rhs, s.jacobian, measured[i], scale=max(1.0, float(np.max(np.abs(measured[i])))))
            out.append(warm[i] - measured[i])
        return np.concatenate(out)

    try:
        result = optimize.least_squares(residual, [1.0], bounds=([0.0], [k_max / start]), method="trf",
                                        x_scale=[0.01], diff_step=[1e-6], xtol=1e-12, ftol=1e-12, gtol=1e-12)
    except ConvergenceError as err:
        raise ConfigError(f"the modulation equations have no steady state near a measured one ({err}); the "
                          "clamped-tail parameters do not describe these tails, or the sweep is not one response "
                          "branch of the parametric resonance") from None
    (estimate,), _ = least_squares_estimates(result.x * start, result.jac / start, result.fun, confidence=confidence)
    return closed, estimate


def fit_coupling(points: Iterable[CoupledPoint], right: ClampedTailModel, left: ClampedTailModel, *, harmonics: int = 5,
                 settle_tolerance: float = 2e-3, confidence: float = CONFIDENCE) -> CouplingFit:
    """Fit k to a coupled sweep given both tails' clamped-tail models; see the module docstring.

    Raises
    ------
    ConfigError
        no nontrivial or too few usable points, or no model response near a measured one.
    """
    used, excluded = _select(list(points), settle_tolerance)
    models = (right, left)
    k_max = float(min(right.values[4], left.values[4]))  # w_i^2 = K_i - k > 0
    closed, first = _first_order(used, models, k_max, confidence)
    theta = np.array([right.values, left.values])
    hb = CoupledHarmonicBalance(harmonics)
    measured = np.concatenate([_real(p.amplitude_ue) for p in used])
    warm = [hb.start_vector(_real(p.amplitude_ue)) for p in used]
    cache: dict = {}

    def model(k: float):
        if k not in cache:
            values, sens = [], []
            for i, p in enumerate(used):
                try:
                    warm[i], s = hb.solve(p.force_g, 2.0 * math.pi * p.frequency_hz, theta, k, warm[i])
                except ConvergenceError:
                    try:
                        warm[i], s = hb.solve(p.force_g, 2.0 * math.pi * p.frequency_hz, theta, k,
                                              hb.start_vector(_real(p.amplitude_ue)))
                    except ConvergenceError as err:
                        raise ConfigError(
                            f"the tails' ODE has no periodic response near the one measured at {p.force_g:.4g} g, "
                            f"{p.frequency_hz:g} Hz for k = {k:.4g} 1/s^2 ({err}); the clamped-tail parameters do "
                            "not describe these tails") from None
                values.append(hb.first_harmonics(warm[i]))
                sens.append(s)
            cache.clear()
            cache[k] = (np.concatenate(values), np.concatenate(sens))
        return cache[k]

    scale = first.value if first.value > 0.0 else 1.0
    result = optimize.least_squares(lambda z: model(float(z[0]) * scale)[0] - measured, [1.0],
                                    jac=lambda z: model(float(z[0]) * scale)[1][:, 10:] * scale,
                                    bounds=([0.0], [k_max / scale]), method="trf", xtol=1e-13, ftol=1e-13,
                                    gtol=1e-13)
    k = float(result.x[0]) * scale
    _, sens = model(k)
    j_k, j_in = sens[:, 10:], sens[:, :10]
    # k(theta_in) solves J_k^T r = 0, so d k / d theta_in = -(J_k^T J_k)^-1 J_k^T J_in.
    dk = -np.linalg.lstsq(j_k, j_in, rcond=None)[0][0]
    covariance_in = np.zeros((10, 10))
    covariance_in[:5, :5], covariance_in[5:, 5:] = right.covariance, left.covariance
    var_in = float(dk @ covariance_in @ dk)
    (estimate,), cov = least_squares_estimates(np.array([k]), j_k, result.fun, confidence=confidence,
                                               extra_covariance=np.array([[var_in]]))
    var_k = float(cov[0, 0])
    # Joint covariance of (K_right, K_left, k): cov(K_i, k) = cov(K_i, theta_in) dk.
    stiffness = np.array([right.values[4], left.values[4]])
    joint = np.zeros((3, 3))
    joint[0, 0], joint[1, 1], joint[2, 2] = right.covariance[4, 4], left.covariance[4, 4], var_k
    for i in range(2):
        joint[i, 2] = joint[2, i] = float(covariance_in[5 * i + 4] @ dk)
    dof = len(result.fun) - 1
    natural, clamped = {}, {}
    for i, tail in enumerate(TAILS):
        w2 = stiffness[i] - k
        if not w2 > 0.0:
            raise ConfigError(f"the fitted coupling k = {k:.4g} 1/s^2 leaves no positive w_{tail}^2 "
                              f"(clamped W^2 = {stiffness[i]:.4g}); the clamped-tail data and the sweep disagree")
        grad = np.zeros(3)
        grad[i], grad[2] = 1.0, -1.0
        natural[tail] = delta_method_estimate(math.sqrt(w2) / (2.0 * math.pi), grad / (4.0 * math.pi * math.sqrt(w2)),
                                              joint, dof, confidence=confidence)
        clamped_grad = np.zeros(3)
        clamped_grad[i] = 1.0 / (4.0 * math.pi * math.sqrt(stiffness[i]))
        clamped[tail] = delta_method_estimate(math.sqrt(stiffness[i]) / (2.0 * math.pi), clamped_grad, joint, dof,
                                              confidence=confidence)
    modes = []
    for m in range(2):
        def mode(z, m=m):
            return math.sqrt(np.linalg.eigvalsh([[z[0], -z[2]], [-z[2], z[1]]])[m]) / (2.0 * math.pi)

        z0 = np.r_[stiffness, k]
        grad = np.array([(mode(z0 + h) - mode(z0 - h)) / (2.0 * h[j]) for j, h in
                         enumerate(np.diag(1e-6 * np.abs(z0)))])
        modes.append(delta_method_estimate(mode(z0), grad, joint, dof, confidence=confidence))
    return CouplingFit(estimate, natural, clamped, tuple(modes), first, closed, result.fun.reshape(-1, 4),
                       var_in / var_k if var_k > 0 else 0.0, tuple(used), tuple(excluded))
