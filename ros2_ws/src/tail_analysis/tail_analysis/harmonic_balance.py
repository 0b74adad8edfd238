"""Periodic responses of the full plant ODE by harmonic balance, with Floquet stability.

The modulation equations (:mod:`~tail_analysis.modulation`) are the first-order
approximation; this module solves for the periodic responses of the ODE itself -- the one
``tail_model.model`` integrates, with the continuous-time control laws of
:mod:`~tail_analysis.closed_loop` (docs/model.md, docs/control_laws.md)::

    u_i'' + W_i^2 u_i + 2 mu_i u_i' + alpha_i u_i^3 + mq_i u_i'|u_i'| - k u_j
        = eta_i u_i F cos(Omega t) + F_d cos(Omega t + tau_i) + c_i(t),        W_i^2 = w_i^2 + k
    c_i = -G_lin u_i' - G_cub u_i'^3 + G_ppf w_i^2 u_f + 4 G_sat w_i u_f^2
    u_f'' + 2 zeta w_f u_f' + w_f^2 u_f = b_ppf w_f^2 u_i + b_sat 4 w_f u_i u_f

Every oscillator (free tails, then one absorber per free tail) is a truncated Fourier series
of the base frequency omega = Omega / rho, ``u_o(t) = a_0 + sum_k (a_k cos k omega t + b_k sin
k omega t)``, k = 1..H, with rho = 2 where the response has half the excitation frequency
(principal parametric resonance; the saturation absorber, whose filter responds at Omega/2
while the tails respond at Omega) and rho = 1 otherwise (primary resonance, PPF). All
harmonics 0..H are kept (no symmetry is imposed), so a symmetry-breaking bifurcation is a
branch point like any other. The unknowns are ``x = (a_0, a_1, b_1, ..., a_H, b_H)`` per
oscillator, in ue; ``a_h, b_h`` at each oscillator's response harmonic (h = 1, or h = 2 for
the tails of the saturation case) are the modulation equations' ``p, q`` with the same time
origin (excitation phase 0 at t = 0), so the first-order solution is a start and
:meth:`HarmonicBalanceSystem.amplitudes` the quantity the theory predicts (what
``response.harmonic_fit`` measures in a simulation).

Residual (alternating frequency-time, AFT): the series and their derivatives are evaluated at
N equally spaced instants of one period, the ODE's residual is formed there -- every term,
nonlinear or not -- and projected back on the harmonics (Galerkin): R = P r(t_n), divided by
2 W_right so that it is in ue/s like the modulation equations' right-hand side (the
continuation's tolerances are scaled for that). The Jacobian is assembled the same way from
the partial derivatives of r at the instants, exactly (no differencing): polynomial terms are
projected without aliasing when N > 4H (cubic) and the quadratic damping u'|u'| -- C1 only,
its derivative 2|u'| has a kink where u' = 0, so its Fourier coefficients decay as k^-3 -- with
an aliasing error that falls as N^-3 (N = 128 by default). As for the modulation equations the
|u'|u' term makes the residual C1 at the trivial solution, so pitchforks off it have the same
corner (:mod:`~tail_analysis.continuation`), and :meth:`~HarmonicBalanceSystem.quadratic_part`
gives its degree-2 part for their local criticality.

Stability: the Floquet exponents of the variational equations along the solution
(:mod:`~tail_analysis.floquet`; fourth-order Magnus over one base period), returned by
:meth:`~HarmonicBalanceSystem.stability_eigenvalues` in place of the equilibria's eigenvalues,
so that :class:`~tail_analysis.continuation.Continuation` traces, classifies and
locates bifurcations of the ODE's periodic responses with the same code as for the
modulation equations: folds, branch points (the trivial solution's instability boundaries
are where its Floquet multiplier over one base period passes +1, i.e. the multiplier over
the excitation period passes -1) and Neimark-Sacker points (a complex pair of multipliers
through the unit circle; reported as ``hopf``: where the modulation equations have a Hopf
point and a periodically modulated response starts).

Choices (the issue is silent): the laws are the idealised continuous ones on the true state,
not ``tail_controllers``' sampled DSP laws (0.5 ms zero-order hold, velocity from an observer
on filtered strain): those make the closed loop a sampled-data system whose periodic responses
are not those of an ODE, and the continuous laws are what the modulation equations and the
census model; the hold alone is a delay of a quarter millisecond (0.8 degrees at 9 Hz).
Amplitudes are those of the response harmonic; :meth:`~HarmonicBalanceSystem.peak_ue` gives
the peak of the whole series.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from tail_common.config import param, validate
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters

from .floquet import exponents, gauss_nodes, monodromy
from .modulation import PARAMETERS, CaseConfig, ModulationSystem, oscillator_labels


__all__ = ["HarmonicBalanceSettings", "HarmonicBalanceSystem"]


_LAWS = ("linear_velocity", "cubic_velocity", "ppf", "saturation")


@dataclasses.dataclass(frozen=True)
class HarmonicBalanceSettings:
    """Truncation and sampling of the harmonic balance."""

    harmonics: int = param(7, description="H: harmonics 0..H of the base frequency kept per oscillator", ge=1)
    samples: int = param(64, description="N: AFT instants per base period (> 4 H for the cubic terms)", ge=8)
    floquet_steps: int = param(64, description="Magnus steps per base period for the monodromy matrix", ge=8)

    def __post_init__(self) -> None:
        validate(self)
        if self.samples <= 4 * self.harmonics:
            raise ConfigError(f"harmonic balance: samples = {self.samples} aliases the cubic terms of "
                              f"{self.harmonics} harmonics; accepted: samples > 4 x harmonics = {4 * self.harmonics}")


@dataclasses.dataclass(frozen=True)
class _Basis:
    """Fourier basis at a set of instants tau = omega t (rows) and the forcing there."""

    e: np.ndarray        # (N, nH) values
    e_tau: np.ndarray    # (N, nH) d/dtau
    e_tau2: np.ndarray   # (N, nH) d2/dtau2
    cos_rho: np.ndarray  # (N,) cos(rho tau) = cos(Omega t)
    sin_rho: np.ndarray  # (N,)


def _basis(tau: np.ndarray, harmonics: int, rho: int) -> _Basis:
    k = np.arange(1, harmonics + 1)
    e = np.empty((tau.size, 2 * harmonics + 1))
    e_tau = np.zeros_like(e)
    e[:, 0] = 1.0
    kt = np.outer(tau, k)
    e[:, 1::2], e[:, 2::2] = np.cos(kt), np.sin(kt)
    e_tau[:, 1::2], e_tau[:, 2::2] = -k * np.sin(kt), k * np.cos(kt)
    e_tau2 = np.zeros_like(e)
    e_tau2[:, 1:] = -(np.repeat(k, 2) ** 2) * e[:, 1:]
    return _Basis(e, e_tau, e_tau2, np.cos(rho * tau), np.sin(rho * tau))


class HarmonicBalanceSystem:
    """Harmonic-balance equations R(x; lambda) = 0 of one case of the full ODE (module docstring).

    The same interface as :class:`~tail_analysis.modulation.ModulationSystem` where the
    continuation needs it (``rhs``, ``jacobian``, ``parameter_derivative``, ``at``, ``amplitudes``,
    ``labels``, ``symmetric_image``, ``quadratic_part``), plus ``stability_eigenvalues`` (Floquet
    exponents, 1/s). ``x`` has shape ``(n,)`` or ``(n, batch)`` where noted, n = oscillators x (2H + 1).

    Parameters
    ----------
    plant : PlantParameters
    case : CaseConfig
    settings : HarmonicBalanceSettings
    """

    def __init__(self, plant: PlantParameters, case: CaseConfig,
                 settings: HarmonicBalanceSettings = HarmonicBalanceSettings()):
        self.plant, self.case, self.settings = plant, case, settings
        self.tails = case.free_tails
        n_t = len(self.tails)
        self.n_oscillators = m = n_t * (2 if case.has_absorbers else 1)
        self.harmonics = H = settings.harmonics
        self.n_terms = 2 * H + 1
        self.dimension = m * self.n_terms
        self.rho = 2 if (case.excitation == "parametric" or case.control == "saturation") else 1
        # Response harmonic per oscillator (tails of the saturation case respond at Omega = 2 omega).
        tail_h = 2 if case.control == "saturation" else 1
        self.response_harmonic = np.array([tail_h] * n_t + [1] * (m - n_t))
        reference = ModulationSystem(plant, case)
        self._norm = 0.5 / reference.linear_frequency_rad_s(0)
        # Per-oscillator constants (tails first, then filters; zero where a term is absent).
        self._W2 = np.zeros(m)
        self._two_mu = np.zeros(m)
        self._alpha = np.zeros(m)
        self._mq = np.zeros(m)
        self._eta = np.zeros(m)
        self._w = np.zeros(m)
        self._controlled = np.zeros(m)
        self._partner = -np.ones(m, dtype=int)  # tail -> other free tail
        self._tail_of_filter = -np.ones(m, dtype=int)
        controlled = {"both": (0, 1), "right": (0,), "left": (1,)}[case.controlled_tails]
        for o, tail in enumerate(self.tails):
            p = plant.tail(TAILS[tail])
            self._W2[o] = reference.linear_frequency_rad_s(tail) ** 2
            self._two_mu[o] = 2.0 * p.linear_damping_per_s
            self._alpha[o] = p.cubic_stiffness_per_s2_ue2
            self._mq[o] = p.quadratic_damping_per_ue
            self._eta[o] = p.parametric_gain_per_s2_g
            self._w[o] = p.natural_frequency_rad_s
            self._controlled[o] = 1.0 if tail in controlled else 0.0
            if n_t == 2:
                self._partner[o] = 1 - o
            if case.has_absorbers:
                self._tail_of_filter[n_t + o] = o
        self._k = plant.coupling_per_s2
        self._tau_phase = np.array([case.exciter_phase_rad[t] for t in self.tails])
        # Absorber frequencies: the modulation system owns the tuning rule; tracking absorbers follow Omega.
        self._omega_big_ref = 2.0 * math.pi * case.frequency_hz
        self._wf_ref = np.array([reference.absorber_frequency_rad_s(t) for t in self.tails]) \
            if case.has_absorbers else np.zeros(0)
        self._wf_rate = 0.0 if case.absorber_tuning == "natural" else (1.0 if case.control == "ppf" else 0.5)
        # Bases: the AFT instants and the Gauss nodes of the Floquet integration (tau = omega t).
        N = settings.samples
        self._aft = _basis(2.0 * math.pi * np.arange(N) / N, H, self.rho)
        weights = np.full(self.n_terms, 2.0 / N)
        weights[0] = 1.0 / N
        self._project = weights[:, None] * self._aft.e.T           # (nH, N): P, with P E = I
        self._d = np.zeros((self.n_terms, self.n_terms))          # d/dtau in coefficient space
        for k in range(1, H + 1):
            self._d[2 * k - 1, 2 * k], self._d[2 * k, 2 * k - 1] = k, -k
        self._d2 = self._d @ self._d
        self._nodes = _basis(gauss_nodes(2.0 * math.pi, settings.floquet_steps).ravel(), H, self.rho)
        self.n_nodes_total = 2 * settings.floquet_steps
        self._zeros = np.zeros(m)
        self._is_filter = (np.arange(m) >= n_t).astype(float)
        full_cos, full_sin = np.zeros(m), np.zeros(m)
        full_cos[:n_t], full_sin[:n_t] = np.cos(self._tau_phase), np.sin(self._tau_phase)
        self._cos_tau, self._sin_tau = full_cos, full_sin
        self._set_operating_point()

    # -- the operating point ---------------------------------------------------------------------
    def _set_operating_point(self) -> None:
        case = self.case
        n_t = len(self.tails)
        self.excitation_rad_s = big = 2.0 * math.pi * case.frequency_hz
        self.omega = om = big / self.rho
        self.period_s = 2.0 * math.pi / om
        F = case.amplitude_g
        if case.excitation == "parametric":
            self._par, self._dir_cos, self._dir_sin = self._eta * F, self._zeros, self._zeros
        else:
            force = F * self.plant.exciter_force_ue_per_s2_per_g
            self._par, self._dir_cos, self._dir_sin = self._zeros, force * self._cos_tau, force * self._sin_tau
        law_gain = case.gain * self._controlled
        self._gains = {name: (law_gain if case.control == name else self._zeros) for name in _LAWS}
        if case.has_absorbers:
            self._wf = self._zeros.copy()
            self._wf[n_t:] = self._wf_ref + self._wf_rate * (big - self._omega_big_ref)
            self._zeta = self._is_filter * case.absorber_damping_ratio
        else:
            self._wf = self._zeta = self._zeros
        # Combined coefficients of u, u_tau, u_tau|u_tau| and u_tau^3 in the residual (every oscillator).
        self._c_u = (self._W2 + self._wf ** 2)[:, None]
        self._c_ut = ((self._two_mu + self._gains["linear_velocity"] + 2.0 * self._zeta * self._wf) * om)[:, None]
        self._c_quad = (self._mq * om * om)[:, None]
        self._c_cub = (self._gains["cubic_velocity"] * om ** 3)[:, None]
        self._cubic_law = case.control == "cubic_velocity" and case.gain != 0.0

    def at(self, name: str, value: float, *, checked: bool = True) -> "HarmonicBalanceSystem":
        """The same case with continuation parameter ``name`` set to ``value`` (``checked=False``: no validation)."""
        if name not in PARAMETERS:
            raise ConfigError(f"continuation parameter {name!r} is unknown; accepted: {', '.join(PARAMETERS)}")
        out = object.__new__(HarmonicBalanceSystem)
        out.__dict__.update(self.__dict__)
        if checked:
            out.case = self.case.with_parameter(name, value)
        else:
            out.case = copy.copy(self.case)
            object.__setattr__(out.case, name, float(value))
        out._set_operating_point()
        return out

    # -- time-domain terms -------------------------------------------------------------------------
    def _coefficients(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape[0] != self.dimension:
            raise ValueError(f"state has {x.shape[0]} components, the harmonic balance of {self.case.case} has "
                             f"{self.dimension} ({self.n_oscillators} oscillators x {self.n_terms} terms)")
        return x.reshape((self.n_oscillators, self.n_terms) + x.shape[1:])

    def _fields(self, c: np.ndarray, basis: _Basis):
        """(u, du/dtau) of every oscillator at the instants of ``basis``: each (m, N)."""
        u = c @ basis.e.T
        u_tau = c @ basis.e_tau.T
        return u, u_tau

    def _residual_time(self, u: np.ndarray, ut: np.ndarray, utt: np.ndarray, basis: _Basis) -> np.ndarray:
        """r_o(t_n): the ODE residual (inertia + every other term - forcing), ue/s^2, shape (m, N)."""
        n_t = len(self.tails)
        g = self._gains
        r = self.omega ** 2 * utt + self._c_u * u + self._c_ut * ut + self._alpha[:, None] * u ** 3 \
            + self._c_quad * ut * np.abs(ut) - self._par[:, None] * basis.cos_rho * u
        if self._cubic_law:
            r += self._c_cub * ut ** 3
        if self.case.excitation == "primary":
            r -= self._dir_cos[:, None] * basis.cos_rho - self._dir_sin[:, None] * basis.sin_rho
        if n_t == 2:
            r[:2] -= self._k * u[1::-1]
        if self.case.has_absorbers:
            w_f = self._wf[n_t:, None]
            uf, ui = u[n_t:], u[:n_t]
            if self.case.control == "ppf":
                r[:n_t] -= (g["ppf"][:n_t] * self._w[:n_t] ** 2)[:, None] * uf
                r[n_t:] -= w_f * w_f * ui
            else:
                r[:n_t] -= (4.0 * g["saturation"][:n_t] * self._w[:n_t])[:, None] * uf * uf
                r[n_t:] -= 4.0 * w_f * ui * uf
        return r

    def _partials(self, u: np.ndarray, ut: np.ndarray, basis: _Basis) -> tuple[np.ndarray, np.ndarray]:
        """dr_o/du_p and dr_o/du_tau,p at the instants: each (m, m, N) (the inertia term aside)."""
        m, n_t = self.n_oscillators, len(self.tails)
        g = self._gains
        du = np.zeros((m, m, u.shape[-1]))
        dut = np.zeros_like(du)
        diag = np.arange(m)
        du[diag, diag] = self._c_u + 3.0 * self._alpha[:, None] * u * u - self._par[:, None] * basis.cos_rho
        d_ut = self._c_ut + 2.0 * self._c_quad * np.abs(ut)
        if self._cubic_law:
            d_ut = d_ut + 3.0 * self._c_cub * ut * ut
        dut[diag, diag] = d_ut
        if n_t == 2:
            du[0, 1] -= self._k
            du[1, 0] -= self._k
        if self.case.has_absorbers:
            w_f = self._wf[n_t:, None]
            for o in range(n_t):
                f = n_t + o
                if self.case.control == "ppf":
                    du[o, f] -= g["ppf"][o] * self._w[o] ** 2
                    du[f, o] -= w_f[o] ** 2
                else:
                    du[o, f] -= 8.0 * g["saturation"][o] * self._w[o] * u[f]
                    du[f, o] -= 4.0 * w_f[o] * u[f]
                    du[f, f] -= 4.0 * w_f[o] * u[o]
        return du, dut

    # -- the equations -----------------------------------------------------------------------------
    def rhs(self, x: np.ndarray) -> np.ndarray:
        """R(x): the projected residual, ue/s (normalised by 2 W_right); batch over a trailing axis."""
        c = self._coefficients(x)
        if c.ndim == 3:
            return np.column_stack([self.rhs(x[:, j]) for j in range(x.shape[1])])
        u, ut = self._fields(c, self._aft)
        r = self._residual_time(u, ut, c @ self._aft.e_tau2.T, self._aft)
        return (r @ self._project.T).ravel() * self._norm

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """dR/dx, shape (n, n), assembled from the partial derivatives at the AFT instants (exact)."""
        c = self._coefficients(x)
        u, ut = self._fields(c, self._aft)
        du, dut = self._partials(u, ut, self._aft)
        m, nH = self.n_oscillators, self.n_terms
        e, et, P = self._aft.e, self._aft.e_tau, self._project
        # J[o, :, p, :] = P (du[o, p] * E + dut[o, p] * E_tau); the inertia term projects to omega^2 D^2 exactly.
        blocks = (P[None, None] * du[:, :, None, :]) @ e + (P[None, None] * dut[:, :, None, :]) @ et
        blocks[np.arange(m), np.arange(m)] += self.omega ** 2 * self._d2
        return blocks.transpose(0, 2, 1, 3).reshape(m * nH, m * nH) * self._norm

    def parameter_derivative(self, x: np.ndarray, name: str) -> np.ndarray:
        """dR/dlambda for ``frequency_hz`` (per Hz), ``amplitude_g`` (per g) or ``gain`` (per unit gain), analytic."""
        if name not in PARAMETERS:
            raise ConfigError(f"continuation parameter {name!r} is unknown; accepted: {', '.join(PARAMETERS)}")
        c = self._coefficients(x)
        u, ut = self._fields(c, self._aft)
        b = self._aft
        m, n_t = self.n_oscillators, len(self.tails)
        om = self.omega
        dr = np.zeros_like(u)
        if name == "amplitude_g":
            if self.case.excitation == "parametric":
                dr = -self._eta[:, None] * (np.arange(m) < n_t)[:, None] * b.cos_rho * u
            else:
                force = self.plant.exciter_force_ue_per_s2_per_g
                dr[:n_t] = -force * (np.cos(self._tau_phase)[:, None] * b.cos_rho
                                     - np.sin(self._tau_phase)[:, None] * b.sin_rho)
        elif name == "gain":
            law = self.case.control
            ctl = self._controlled[:n_t, None]
            if law == "linear_velocity":
                dr[:n_t] = ctl * om * ut[:n_t]
            elif law == "cubic_velocity":
                dr[:n_t] = ctl * om ** 3 * ut[:n_t] ** 3
            elif law == "ppf":
                dr[:n_t] = -ctl * (self._w[:n_t] ** 2)[:, None] * u[n_t:]
            elif law == "saturation":
                dr[:n_t] = -ctl * 4.0 * self._w[:n_t, None] * u[n_t:] ** 2
        else:
            # d/dOmega through omega = Omega / rho and, for tracking absorbers, w_f; then per Hz.
            utt = c @ b.e_tau2.T
            g = self._gains
            d_omega = 1.0 / self.rho
            d_r_omega = (2.0 * om * utt + (self._two_mu + g["linear_velocity"])[:, None] * ut
                         + 2.0 * (self._zeta * self._wf)[:, None] * ut
                         + (2.0 * self._mq * om)[:, None] * ut * np.abs(ut)
                         + (3.0 * g["cubic_velocity"] * om * om)[:, None] * ut ** 3)
            dr = d_omega * d_r_omega
            if self.case.has_absorbers and self._wf_rate:
                w_f = self._wf[n_t:, None]
                uf, ui = u[n_t:], u[:n_t]
                d_r_wf = 2.0 * self._zeta[n_t:, None] * om * ut[n_t:] + 2.0 * w_f * uf
                d_r_wf -= 2.0 * w_f * ui if self.case.control == "ppf" else 4.0 * ui * uf
                dr[n_t:] += self._wf_rate * d_r_wf
            dr = dr * 2.0 * math.pi
        return (dr @ self._project.T).ravel() * self._norm

    def quadratic_part(self, x: np.ndarray) -> np.ndarray:
        """R of the quadratic-damping terms alone, mq u'|u'|.

        Positively homogeneous of degree 2 (it sets the pitchforks' criticality).
        """
        c = self._coefficients(x)
        _, ut = self._fields(c, self._aft)
        r = (self._mq * self.omega ** 2)[:, None] * ut * np.abs(ut)
        return (r @ self._project.T).ravel() * self._norm

    # -- stability ---------------------------------------------------------------------------------
    def variational_matrices(self, x: np.ndarray) -> np.ndarray:
        """A(tau) of the variational equations at the Gauss nodes of :func:`~tail_analysis.floquet.gauss_nodes`.

        In the scaled time tau = omega t with the state (u_o, then du_o/dtau per oscillator), so that every
        entry is of order one (balanced for the Magnus steps); the monodromy matrix over tau in [0, 2 pi] is
        similar to the one over t in [0, T], with the same multipliers. Shape (floquet_steps, 2, 2m, 2m).
        """
        c = self._coefficients(x)
        u, ut = self._fields(c, self._nodes)
        du, dut = self._partials(u, ut, self._nodes)
        m = self.n_oscillators
        om = self.omega
        a = np.zeros((u.shape[-1], 2 * m, 2 * m))
        a[:, :m, m:] = np.eye(m)
        # r = omega^2 u_tautau + h(u, u_tau): d(u_tau)/dtau = -h / omega^2.
        a[:, m:, :m] = -du.transpose(2, 0, 1) / (om * om)
        a[:, m:, m:] = -dut.transpose(2, 0, 1) / (om * om)
        return a.reshape(self.settings.floquet_steps, 2, 2 * m, 2 * m)

    def trivial_variational_matrices(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """:meth:`variational_matrices` of the trivial solution x = 0 at many excitation frequencies at once.

        Only for the cases where x = 0 is a solution (parametric excitation, no absorber): there the partial
        derivatives do not depend on omega except through the damping terms, which are proportional to it.
        Shape (frequencies, floquet_steps, 2, 2m, 2m).
        """
        if self.case.excitation != "parametric" or self.case.has_absorbers:
            raise ValueError(f"{self.case.case} has no trivial solution")
        zero = np.zeros((self.n_oscillators, self.n_nodes_total))
        du, dut = self._partials(zero, zero, self._nodes)
        om = 2.0 * math.pi * np.asarray(frequencies_hz, dtype=float)[:, None, None, None] / self.rho
        m = self.n_oscillators
        a = np.zeros((om.shape[0], zero.shape[-1], 2 * m, 2 * m))
        a[:, :, :m, m:] = np.eye(m)
        a[:, :, m:, :m] = -du.transpose(2, 0, 1)[None] / om ** 2
        a[:, :, m:, m:] = -(dut / self.omega).transpose(2, 0, 1)[None] / om
        return a.reshape(om.shape[0], self.settings.floquet_steps, 2, 2 * m, 2 * m)

    def monodromy(self, x: np.ndarray) -> np.ndarray:
        """Monodromy matrix over one base period, in the (u, du/dtau) state of :meth:`variational_matrices`."""
        return monodromy(self.variational_matrices(x), 2.0 * math.pi)

    def stability_eigenvalues(self, x: np.ndarray) -> np.ndarray:
        """Floquet exponents log(mu) / T over the base period T = 2 pi / omega (1/s): stable if all real parts < 0."""
        return exponents(self.monodromy(x), self.period_s)

    # -- outputs -----------------------------------------------------------------------------------
    def amplitudes(self, x: np.ndarray) -> np.ndarray:
        """Oscillation amplitude of each oscillator, sqrt(sum_k>=1 a_k^2 + b_k^2).

        sqrt 2 x the rms of its oscillating part: the first-order theory's a, whatever harmonic the response
        is at. Shape (m,) or (m, batch).
        """
        c = self._coefficients(x)
        return np.sqrt((c[:, 1:] ** 2).sum(axis=1))

    def harmonic_amplitudes(self, x: np.ndarray, harmonic: int | None = None) -> np.ndarray:
        """Amplitude sqrt(a_h^2 + b_h^2) of harmonic h of each oscillator (default: its response harmonic)."""
        c = self._coefficients(x)
        rows = np.arange(self.n_oscillators)
        h = self.response_harmonic if harmonic is None else np.full(self.n_oscillators, int(harmonic))
        return np.hypot(c[rows, 2 * h - 1], c[rows, 2 * h])

    def peak_ue(self, x: np.ndarray) -> np.ndarray:
        """max |u_o(t)| over the period of each oscillator (at the AFT instants), shape (m,)."""
        u, _ = self._fields(self._coefficients(x), self._aft)
        return np.abs(u).max(axis=-1)

    def labels(self) -> tuple[str, ...]:
        """Names of the oscillators in state order (:func:`~tail_analysis.modulation.oscillator_labels`)."""
        return oscillator_labels(self.case)

    def symmetric_image(self, x: np.ndarray) -> np.ndarray | None:
        """The solution's image under the ODE's Z2 symmetry, or None: u -> -u (parametric), u_f -> -u_f (saturation)."""
        x = np.asarray(x, dtype=float)
        if self.case.excitation == "parametric" and not self.case.has_absorbers:
            return -x
        if self.case.control == "saturation":
            y = x.copy()
            y[len(self.tails) * self.n_terms:] *= -1.0
            return y
        return None

    def symmetric_images(self, x: np.ndarray) -> list:
        """Images of a solution under every symmetry of the ODE's periodic responses (same amplitudes).

        Generated by a shift by half the base period where the forcing is periodic in it (rho = 2: the
        excitation period), which flips the odd harmonics; u -> -u (parametric); each saturation filter's
        u_f -> -u_f alone; and for rho = 1 (primary, PPF) (u, t) -> (-u, t + T/2), which flips the even
        harmonics. A symmetric response (odd harmonics only, the usual one) is fixed by one of them: a branch
        point on it where even harmonics appear is a symmetry-breaking pitchfork.
        """
        c = self._coefficients(np.asarray(x, dtype=float))
        odd = np.zeros(self.n_terms, dtype=bool)
        odd[1::2] = odd[2::2] = (np.arange(1, self.harmonics + 1) % 2 == 1)
        m, n_t = self.n_oscillators, len(self.tails)
        if self.rho == 1:
            generators = [np.where(odd[None, :], 1.0, -1.0) * np.ones((m, 1))]
        else:
            generators = [np.where(odd[None, :], -1.0, 1.0) * np.ones((m, 1))]
            if self.case.excitation == "parametric" and not self.case.has_absorbers:
                generators.append(-np.ones((m, self.n_terms)))
            if self.case.control == "saturation":
                for f in range(n_t, m):
                    flip = np.ones((m, self.n_terms))
                    flip[f] = -1.0
                    generators.append(flip)
        # Every product of the generators (sign patterns), the identity left out.
        group = [np.ones((m, self.n_terms))]
        for g in generators:
            group += [g * h for h in group]
        seen, images = set(), []
        for sign in group[1:]:
            key = sign.tobytes()
            if key not in seen and not np.all(sign == 1.0):
                seen.add(key)
                images.append((sign * c).ravel())
        return images

    def from_modulation(self, x_modulation: np.ndarray) -> np.ndarray:
        """Harmonic-balance start from a first-order state (p, q per oscillator): the response harmonic only."""
        xm = np.asarray(x_modulation, dtype=float)
        c = np.zeros((self.n_oscillators, self.n_terms))
        h = self.response_harmonic
        for o in range(self.n_oscillators):
            c[o, 2 * h[o] - 1], c[o, 2 * h[o]] = xm[2 * o], xm[2 * o + 1]
        return c.ravel()

    def time_series(self, x: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """u_o(t) and u_o'(t) of the periodic solution: two arrays of shape (m, len(t_s)), ue and ue/s."""
        tau = self.omega * np.asarray(t_s, dtype=float)
        b = _basis(tau, self.harmonics, self.rho)
        u, ut = self._fields(self._coefficients(x), b)
        return u, self.omega * ut

    def ode_state(self, x: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """Full-ODE state at ``t_s`` on the periodic solution.

        In the layout of :func:`~tail_analysis.closed_loop.state_from_modulation`:
        (u1, v1, u2, v2, u_f right, u_f left, u_f' right, u_f' left).
        """
        u, v = self.time_series(x, np.array([t_s]))
        out = np.zeros(8)
        n_t = len(self.tails)
        for o, tail in enumerate(self.tails):
            out[2 * tail], out[2 * tail + 1] = u[o, 0], v[o, 0]
            if self.case.has_absorbers:
                out[4 + tail], out[6 + tail] = u[n_t + o, 0], v[n_t + o, 0]
        return out
