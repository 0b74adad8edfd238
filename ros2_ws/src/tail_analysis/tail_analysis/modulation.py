"""First-order modulation equations (method of multiple scales) of the twin tails, in Cartesian form.

Five cases of the dissertation (ch. 2.4, 3.2, 5.1, 6.1, 7.2-7.3), derived here
for the ODE the plant integrates (``tail_model.model``; docs/model.md)::

    u_i'' + W_i^2 u_i + 2 mu_i u_i' + alpha_i u_i^3 + mq_i u_i'|u_i'| - k u_j
        = eta_i u_i ab(t) + d_i(t) + c_i(t),        W_i^2 = w_i^2 + k

with ab = F cos(Omega t) (shaker, principal parametric resonance, Omega ~ 2 W_i),
d_i = F_d cos(Omega t + tau_i) (exciter PZTs, primary resonance, Omega ~ W_i) and
the control force c_i of one of the laws of docs/control_laws.md (model units):

=================  ===============================  ==================================================
law                force on tail i                  controller state
=================  ===============================  ==================================================
linear_velocity    -G u_i'                          --
cubic_velocity     -G u_i'^3                        --
ppf                G w_i^2 u_f                      u_f'' + 2 zeta w_f u_f' + w_f^2 u_f = w_f^2 u_i
saturation         4 G w_i u_f^2                    u_f'' + 2 zeta w_f u_f' + w_f^2 u_f = 4 w_f u_i u_f
=================  ===============================  ==================================================

``w_i`` in the forces is the tail's ODE natural frequency (``natural_frequency_hz``); the
absorber damping ``zeta`` is a damping *ratio* (the dissertation calls zeta_3,4 = 0.01 ... 0.3
"damping ratios"), as the controllers of ``tail_controllers.laws`` read it.

Derivation (recorded here because the OCR's equations are garbled)
------------------------------------------------------------------
Assumptions: every term except ``u'' + W^2 u`` is of order epsilon (damping,
cubic and quadratic nonlinearities, the coupling k u_j, the forcing, the control
force and, for the absorbers, their coupling terms); the tails are expanded
about their clamped linear frequency ``W_i = sqrt(w_i^2 + k)`` (the exact
linear stiffness of the ODE; the dissertation expands about w_i with the
coupling k (u1 - u2), which differs by O(epsilon^2)); the near-resonances
are Omega = 2 W_i + O(epsilon) (parametric) or Omega = W_i + O(epsilon)
(primary), W_1 - W_2 = O(epsilon) (1:1 internal resonance through k), and
for the absorbers w_f = Omega + O(epsilon) (PPF) or 2 w_f = Omega + O(epsilon)
(saturation). At first order, u_i = A_i(T1) exp(i W_i T0) + cc; removing the
secular terms and writing A_i = B_i exp(i (omega - W_i) t) with the response
frequency omega (Omega/2 parametric, Omega primary; Omega for a PPF filter,
Omega/2 for a saturation filter) gives autonomous equations for the complex
amplitudes B, whose Cartesian form is

    B_i = (p_i - i q_i) / 2,     u_i(t) ~ p_i cos(omega t) + q_i sin(omega t),   a_i = sqrt(p_i^2 + q_i^2).

With nu_i = omega - W_i the detuning of tail i, the secular terms give

    B_i' = -(mu_i + i nu_i) B_i + i 3 alpha_i / (2 W_i) |B_i|^2 B_i - 8 mq_i W_i / (3 pi) |B_i| B_i
           - i k / (2 W_i) B_j                                  (coupling, both tails free)
           - i eta_i F / (4 W_i) conj(B_i)                       (parametric)
           - i F_d exp(i tau_i) / (4 W_i)                        (primary)
           - G / 2 B_i                                           (linear velocity feedback)
           - 3 G W_i^2 / 2 |B_i|^2 B_i                           (cubic velocity feedback)
           - i G w_i^2 / (2 W_i) B_f                             (PPF)
           - i 2 G w_i / W_i B_f^2                               (saturation)
    B_f' = -(zeta w_f + i nu_f) B_f - i w_f / 2 B_i              (PPF filter, nu_f = Omega - w_f)
    B_f' = -(zeta w_f + i nu_f) B_f - 2 i B_i conj(B_f)          (saturation filter, nu_f = Omega/2 - w_f)

The quadratic damping term uses the Fourier coefficient of sin|sin|,
(1/2pi) int sin^2 |sin| = 4 / (3 pi); the velocity terms use u' ~ i W_i A_i
(multiple scales' D0). In polar form a' = -mu a - 4 mq W a^2 / (3 pi) + ...,
the dissertation's eq. 2.18. Single tail, parametric, steady:
(eta F / 4W)^2 = (mu + 4 mq W a / 3 pi)^2 + (nu - 3 alpha a^2 / 8 W)^2,
which is eqs. 2.33-2.35 (:func:`single_tail_forcing`).

Jacobians are analytic, through the Wirtinger derivatives dg/dB and
dg/dconj(B) of each term. The quadratic-damping term |B| B is only C1 at B = 0:
its derivatives (3/2)|B| and B^2 / (2|B|) both tend to 0 there, and are set to 0
explicitly at |B| = 0 instead of being differenced across the kink.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import numpy as np

from tail_common.config import param, validate
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters, TailParameters

__all__ = [
    "CASES",
    "CONTROLS",
    "PARAMETERS",
    "CaseConfig",
    "ModulationSystem",
    "single_tail_forcing",
    "duffing_backbone_rad_s",
    "duffing_folds",
]

#: Case name -> (excitation, control law). The dissertation's five cases, with linear and cubic
#: velocity feedback as two laws of the primary case; "parametric_linear" and "primary" are the
#: comparison cases (linear damping under parametric excitation; primary resonance open loop).
CASES = {
    "parametric": ("parametric", "none"),
    "parametric_cubic": ("parametric", "cubic_velocity"),
    "parametric_linear": ("parametric", "linear_velocity"),
    "primary": ("primary", "none"),
    "primary_linear": ("primary", "linear_velocity"),
    "primary_cubic": ("primary", "cubic_velocity"),
    "primary_ppf": ("primary", "ppf"),
    "primary_saturation": ("primary", "saturation"),
}
CONTROLS = ("none", "linear_velocity", "cubic_velocity", "ppf", "saturation")
#: Parameters a response curve can be continued in.
PARAMETERS = ("frequency_hz", "amplitude_g", "gain")
#: Units of the gain G of each law (model units, docs/model.md).
GAIN_UNITS = {"none": "-", "linear_velocity": "1/s", "cubic_velocity": "s/ue^2", "ppf": "-", "saturation": "1/(s ue)"}


@dataclasses.dataclass(frozen=True)
class CaseConfig:
    """One operating point of one case: excitation, control law and its tuning."""

    case: str = param(description="excitation and control law", choices=tuple(CASES))
    amplitude_g: float = param(
        description="F: base acceleration (parametric) or the exciter's quoted 'g' (primary)", unit="g", ge=0.0)
    frequency_hz: float = param(description="excitation frequency Omega / 2 pi", unit="Hz", gt=0.0)
    gain: float = param(0.0, description="control gain G in model units (see GAIN_UNITS)", ge=0.0)
    controlled_tails: str = param("both", description="tails that carry the controller",
                                  choices=("both",) + TAILS)
    absorber_damping_ratio: float = param(0.2, description="zeta in 2 zeta w_f u_f' (PPF, saturation)", ge=0.0)
    absorber_tuning: str = param(
        "tracking",
        description="absorber frequency: 'tracking' = Omega (PPF) or Omega/2 (saturation); "
                    "'natural' = w_i (PPF) or w_i/2 (saturation) of its tail",
        choices=("tracking", "natural"))
    absorber_offset_rad_s: float = param(0.0, description="absorber frequency minus its tuning target", unit="rad/s")
    exciter_phase_rad: tuple[float, ...] = param((0.0, 0.0), description="tau_i of d_i = F cos(Omega t + tau_i)",
                                                 unit="rad")
    clamped_tail: str = param("none", description="tail held fixed (its equations dropped)",
                              choices=("none",) + TAILS)

    def __post_init__(self) -> None:
        validate(self)
        if len(self.exciter_phase_rad) != 2:
            raise ConfigError(f"exciter_phase_rad must list two values (right, left), got {self.exciter_phase_rad!r}")
        if self.clamped_tail != "none" and self.clamped_tail == self.controlled_tails:
            raise ConfigError(f"controlled_tails = {self.controlled_tails!r} is the clamped tail; "
                              "accepted: a free tail or 'both'")

    @property
    def excitation(self) -> str:
        """``'parametric'`` (shaker) or ``'primary'`` (exciter PZTs)."""
        return CASES[self.case][0]

    @property
    def control(self) -> str:
        """Control law name (see :data:`CONTROLS`)."""
        return CASES[self.case][1]

    @property
    def free_tails(self) -> tuple[int, ...]:
        """Indices (0 right, 1 left) of the tails that move."""
        return tuple(i for i, name in enumerate(TAILS) if name != self.clamped_tail)

    @property
    def has_absorbers(self) -> bool:
        """True for PPF and saturation (a filter state per free tail)."""
        return self.control in ("ppf", "saturation")

    def replace(self, **changes: Any) -> "CaseConfig":
        """Copy with fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def with_parameter(self, name: str, value: float) -> "CaseConfig":
        """Copy with continuation parameter ``name`` (one of :data:`PARAMETERS`) set to ``value``."""
        if name not in PARAMETERS:
            raise ConfigError(f"continuation parameter {name!r} is unknown; accepted: {', '.join(PARAMETERS)}")
        return dataclasses.replace(self, **{name: float(value)})

    def parameter(self, name: str) -> float:
        """Value of continuation parameter ``name``."""
        if name not in PARAMETERS:
            raise ConfigError(f"continuation parameter {name!r} is unknown; accepted: {', '.join(PARAMETERS)}")
        return float(getattr(self, name))


@dataclasses.dataclass(frozen=True)
class _Coefficients:
    """Complex coefficients of every term, one entry per oscillator (tails first, then filters).

    Arrays have one entry per oscillator ``o``; a term absent for ``o`` has a 0 coefficient.
    ``partner`` maps a tail to the other tail (coupling), a tail to its filter and a filter
    to its tail (absorbers); -1 where none.
    """

    linear: np.ndarray        # c B_o
    conjugate: np.ndarray     # c conj(B_o)
    cubic: np.ndarray         # c |B_o|^2 B_o
    quadratic: np.ndarray     # c |B_o| B_o
    constant: np.ndarray      # c
    coupling: np.ndarray      # c B_partner (tail-tail)
    absorber_in: np.ndarray   # c B_filter (PPF) or c B_filter^2 (saturation), on tails
    filter_in: np.ndarray     # c B_tail (PPF) or c B_tail conj(B_filter) (saturation), on filters


_COEFFICIENT_FIELDS = tuple(f.name for f in dataclasses.fields(_Coefficients))


def oscillator_labels(case: CaseConfig) -> tuple[str, ...]:
    """Names of a case's oscillators in state order, e.g. ('right', 'left', 'right_absorber', ...)."""
    names = tuple(TAILS[t] for t in case.free_tails)
    if case.has_absorbers:
        names = names + tuple(f"{n}_absorber" for n in names)
    return names


class ModulationSystem:
    """The modulation equations of one case at one operating point: x' = f(x).

    The state ``x`` is real, ``(p_1, q_1, p_2, q_2, [p_f1, q_f1, p_f2, q_f2])`` for the free
    tails and then their absorbers (units: ue; absorber amplitudes in the filter's units, ue
    for PPF). Functions accept ``x`` of shape ``(n,)`` or a batch ``(n, N)``.

    Parameters
    ----------
    plant : PlantParameters
    case : CaseConfig
    """

    def __init__(self, plant: PlantParameters, case: CaseConfig):
        self.plant = plant
        self.case = case
        self.tails = case.free_tails
        n_tails = len(self.tails)
        self.n_oscillators = n_tails * (2 if case.has_absorbers else 1)
        self.dimension = 2 * self.n_oscillators
        self._tail_of = np.array(list(range(n_tails)) * (2 if case.has_absorbers else 1))
        partner = -np.ones(self.n_oscillators, dtype=int)
        if n_tails == 2:
            partner[:2] = (1, 0)
        self._coupling_partner = partner
        self._absorber_partner = (np.concatenate([np.arange(n_tails) + n_tails, np.arange(n_tails)])
                                  if case.has_absorbers else -np.ones(self.n_oscillators, dtype=int))
        self._coefficients = self._build(case, rate_of=None)
        self._rates: dict[str, _Coefficients] = {}

    # -- construction --------------------------------------------------------------------------
    def tail_parameters(self, o: int) -> TailParameters:
        """Parameters of the tail that oscillator ``o`` belongs to."""
        return self.plant.tail(TAILS[self.tails[self._tail_of[o]]])

    def linear_frequency_rad_s(self, tail: int) -> float:
        """W_i = sqrt(w_i^2 + k) of tail index ``tail`` (0 right, 1 left), rad/s."""
        w = self.plant.tail(TAILS[tail]).natural_frequency_rad_s
        return math.sqrt(w * w + self.plant.coupling_per_s2)

    def response_frequency_rad_s(self) -> tuple[float, float]:
        """(tails, absorbers) response frequencies omega in rad/s (the rotating frames)."""
        big_omega = 2.0 * math.pi * self.case.frequency_hz
        tails = 0.5 * big_omega if self.case.excitation == "parametric" else big_omega
        absorbers = big_omega if self.case.control == "ppf" else 0.5 * big_omega
        return tails, absorbers

    def absorber_frequency_rad_s(self, tail: int) -> float:
        """w_f of the absorber on tail index ``tail``, rad/s."""
        case = self.case
        if case.absorber_tuning == "tracking":
            target = self.response_frequency_rad_s()[1]
        else:
            w = self.plant.tail(TAILS[tail]).natural_frequency_rad_s
            target = w if case.control == "ppf" else 0.5 * w
        return target + case.absorber_offset_rad_s

    def _build(self, case: CaseConfig, rate_of: str | None) -> _Coefficients:
        """Coefficients, or with ``rate_of`` their derivatives with respect to that parameter.

        Every coefficient is affine in each continuation parameter, and f is linear in the
        coefficients, so df/dlambda is f evaluated with the coefficient rates.
        """
        m = self.n_oscillators
        z = {name: np.zeros(m, dtype=complex) for name in
             ("linear", "conjugate", "cubic", "quadratic", "constant", "coupling", "absorber_in", "filter_in")}
        k = self.plant.coupling_per_s2
        both = len(self.tails) == 2
        F = case.amplitude_g
        omega_t, omega_f = self.response_frequency_rad_s()
        d_omega_t = (math.pi if case.excitation == "parametric" else 2.0 * math.pi)  # d omega / d f_Hz
        d_omega_f = (2.0 * math.pi if case.control == "ppf" else math.pi)
        controlled = {"both": (0, 1), "right": (0,), "left": (1,)}[case.controlled_tails]
        n_t = len(self.tails)
        for o, tail in enumerate(self.tails):
            p = self.plant.tail(TAILS[tail])
            W = self.linear_frequency_rad_s(tail)
            nu = omega_t - W
            G = case.gain if tail in controlled else 0.0
            g_rate = 1.0 if (rate_of == "gain" and tail in controlled) else 0.0
            law = case.control
            if rate_of is None:
                z["linear"][o] = -(p.linear_damping_per_s + (0.5 * G if law == "linear_velocity" else 0.0)) - 1j * nu
                z["cubic"][o] = 1.5j * p.cubic_stiffness_per_s2_ue2 / W - (
                    1.5 * G * W * W if law == "cubic_velocity" else 0.0)
                z["quadratic"][o] = -8.0 * p.quadratic_damping_per_ue * W / (3.0 * math.pi)
                if both:
                    z["coupling"][o] = -0.5j * k / W
                if case.excitation == "parametric":
                    z["conjugate"][o] = -0.25j * p.parametric_gain_per_s2_g * F / W
                else:
                    force = F * self.plant.exciter_force_ue_per_s2_per_g
                    z["constant"][o] = -0.25j * force * np.exp(1j * case.exciter_phase_rad[tail]) / W
                w = p.natural_frequency_rad_s
                if law == "ppf":
                    z["absorber_in"][o] = -0.5j * G * w * w / W
                elif law == "saturation":
                    z["absorber_in"][o] = -2.0j * G * w / W
            elif rate_of == "frequency_hz":
                z["linear"][o] = -1j * d_omega_t
            elif rate_of == "amplitude_g":
                if case.excitation == "parametric":
                    z["conjugate"][o] = -0.25j * p.parametric_gain_per_s2_g / W
                else:
                    z["constant"][o] = (-0.25j * self.plant.exciter_force_ue_per_s2_per_g
                                        * np.exp(1j * case.exciter_phase_rad[tail]) / W)
            elif rate_of == "gain":
                w = p.natural_frequency_rad_s
                if law == "linear_velocity":
                    z["linear"][o] = -0.5 * g_rate
                elif law == "cubic_velocity":
                    z["cubic"][o] = -1.5 * W * W * g_rate
                elif law == "ppf":
                    z["absorber_in"][o] = -0.5j * w * w / W * g_rate
                elif law == "saturation":
                    z["absorber_in"][o] = -2.0j * w / W * g_rate
            if case.has_absorbers:
                f = n_t + o
                w_f = self.absorber_frequency_rad_s(tail)
                tracking = case.absorber_tuning == "tracking"
                zeta = case.absorber_damping_ratio
                if rate_of is None:
                    z["linear"][f] = -zeta * w_f - 1j * (omega_f - w_f)
                    z["filter_in"][f] = -0.5j * w_f if case.control == "ppf" else -2.0j
                elif rate_of == "frequency_hz":
                    if not tracking:
                        z["linear"][f] = -1j * d_omega_f
                    else:
                        z["linear"][f] = -zeta * d_omega_f
                        if case.control == "ppf":
                            z["filter_in"][f] = -0.5j * d_omega_f
        return _Coefficients(**z)

    # -- evaluation ----------------------------------------------------------------------------
    def _complex(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape[0] != self.dimension:
            raise ValueError(f"state has {x.shape[0]} components, the {self.case.case} system has {self.dimension}")
        return 0.5 * (x[0::2] - 1j * x[1::2])

    def _g(self, B: np.ndarray, c: _Coefficients) -> np.ndarray:
        """dB/dt for complex amplitudes B of shape (m,) or (m, N)."""
        col = (slice(None),) + (None,) * (B.ndim - 1)
        mod = np.abs(B)
        g = (c.linear[col] * B + c.conjugate[col] * np.conj(B) + c.cubic[col] * mod * mod * B
             + c.quadratic[col] * mod * B + c.constant[col])
        if (self._coupling_partner >= 0).any():
            j = np.where(self._coupling_partner >= 0, self._coupling_partner, 0)
            g = g + c.coupling[col] * B[j]
        if self.case.has_absorbers:
            j = self._absorber_partner
            n_t = len(self.tails)
            partner = B[j]
            if self.case.control == "ppf":
                g = g + c.absorber_in[col] * partner + c.filter_in[col] * partner
            else:
                tails, filters = slice(0, n_t), slice(n_t, None)
                g[tails] = g[tails] + c.absorber_in[:n_t][col] * partner[tails] ** 2
                g[filters] = g[filters] + c.filter_in[n_t:][col] * partner[filters] * np.conj(B[filters])
        return g

    @staticmethod
    def _real(g: np.ndarray) -> np.ndarray:
        out = np.empty((2 * g.shape[0],) + g.shape[1:])
        out[0::2] = 2.0 * g.real
        out[1::2] = -2.0 * g.imag
        return out

    def rhs(self, x: np.ndarray) -> np.ndarray:
        """f(x): slow-time derivatives (p', q', ...) in ue/s; batch over trailing axes."""
        return self._real(self._g(self._complex(x), self._coefficients))

    def parameter_derivative(self, x: np.ndarray, name: str) -> np.ndarray:
        """df/dlambda for continuation parameter ``name`` (per Hz, per g, or per unit gain)."""
        if name not in PARAMETERS:
            raise ConfigError(f"continuation parameter {name!r} is unknown; accepted: {', '.join(PARAMETERS)}")
        rates = self._rates.get(name)
        if rates is None:
            rates = self._rates[name] = self._build(self.case, rate_of=name)
        return self._real(self._g(self._complex(x), rates))

    def quadratic_part(self, x: np.ndarray) -> np.ndarray:
        """The quadratic-damping terms alone, -8 mq W |B| B / (3 pi): the degree-2 part of f at B = 0.

        Positively homogeneous of degree 2; it sets the criticality of pitchforks off the trivial
        solution (see :mod:`tail_analysis.continuation`).
        """
        B = self._complex(x)
        col = (slice(None),) + (None,) * (B.ndim - 1)
        return self._real(self._coefficients.quadratic[col] * np.abs(B) * B)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Analytic df/dx, shape (n, n), from the Wirtinger derivatives of every term."""
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging Newton start: reported by the caller
            return self._jacobian(self._complex(x))

    def _jacobian(self, B: np.ndarray) -> np.ndarray:
        c = self._coefficients
        m = self.n_oscillators
        mod = np.abs(B)
        gb = np.zeros((m, m), dtype=complex)    # dg_o / dB_j
        gbb = np.zeros((m, m), dtype=complex)   # dg_o / dconj(B_j)
        diag = np.arange(m)
        # |B|B is C1 only: (3/2)|B| and B^2/(2|B|) -> 0 as B -> 0; set exactly there.
        safe = np.where(mod > 0.0, mod, 1.0)
        half_b2_over_mod = np.where(mod > 0.0, B * (B / (2.0 * safe)), 0.0)
        gb[diag, diag] = c.linear + 2.0 * c.cubic * mod * mod + 1.5 * c.quadratic * mod
        gbb[diag, diag] = c.conjugate + c.cubic * B * B + c.quadratic * half_b2_over_mod
        rows = np.flatnonzero(self._coupling_partner >= 0)
        gb[rows, self._coupling_partner[rows]] += c.coupling[rows]
        if self.case.has_absorbers:
            n_t = len(self.tails)
            j = self._absorber_partner
            if self.case.control == "ppf":
                gb[diag, j] += c.absorber_in + c.filter_in
            else:
                tails = np.arange(n_t)
                filters = np.arange(n_t, m)
                gb[tails, j[tails]] += 2.0 * c.absorber_in[tails] * B[j[tails]]
                gb[filters, j[filters]] += c.filter_in[filters] * np.conj(B[filters])
                gbb[filters, filters] += c.filter_in[filters] * B[j[filters]]
        s, d = gb + gbb, gb - gbb
        jac = np.empty((2 * m, 2 * m))
        jac[0::2, 0::2] = s.real
        jac[0::2, 1::2] = d.imag
        jac[1::2, 0::2] = -s.imag
        jac[1::2, 1::2] = d.real
        return jac

    def at(self, name: str, value: float, *, checked: bool = True) -> "ModulationSystem":
        """The same case with continuation parameter ``name`` set to ``value``.

        ``checked=False`` skips re-validating the case (continuation: its range was checked once).
        """
        if checked:
            return ModulationSystem(self.plant, self.case.with_parameter(name, value))
        if name not in PARAMETERS:
            raise ConfigError(f"continuation parameter {name!r} is unknown; accepted: {', '.join(PARAMETERS)}")
        # Every coefficient is affine in the parameter: shift by (value - current) x its rate.
        delta = float(value) - self.case.parameter(name)
        rates = self._rates.get(name)
        if rates is None:
            rates = self._rates[name] = self._build(self.case, rate_of=name)
        out = object.__new__(ModulationSystem)
        out.__dict__.update(self.__dict__)
        out.case = copy.copy(self.case)
        object.__setattr__(out.case, name, float(value))
        base = self._coefficients
        out._coefficients = _Coefficients(*[getattr(base, f) + delta * getattr(rates, f)
                                            for f in _COEFFICIENT_FIELDS])
        return out

    # -- outputs -------------------------------------------------------------------------------
    def amplitudes(self, x: np.ndarray) -> np.ndarray:
        """a = sqrt(p^2 + q^2) per oscillator, shape (m,) or (m, N)."""
        x = np.asarray(x, dtype=float)
        return np.hypot(x[0::2], x[1::2])

    def labels(self) -> tuple[str, ...]:
        """Names of the oscillators in state order (:func:`oscillator_labels`)."""
        return oscillator_labels(self.case)

    def symmetric_image(self, x: np.ndarray) -> np.ndarray | None:
        """The equilibrium's image under the system's Z2 symmetry, or None if it has none.

        Parametric excitation: u -> -u (both tails), i.e. B -> -B. Saturation absorbers:
        u_f -> -u_f (each filter). PPF, primary open loop and velocity feedback: none.
        """
        x = np.asarray(x, dtype=float)
        if self.case.excitation == "parametric" and not self.case.has_absorbers:
            return -x
        if self.case.control == "saturation":
            y = x.copy()
            y[2 * len(self.tails):] *= -1.0
            return y
        return None

    def symmetric_images(self, x: np.ndarray) -> list:
        """Images under every symmetry.

        :meth:`symmetric_image`, and for the saturation absorbers with two free tails each filter flipped
        alone (u_f1 -> -u_f1 leaves the equations unchanged: the tail force is quadratic in u_f, the filter's
        input linear in it).
        """
        img = self.symmetric_image(x)
        if img is None:
            return []
        out = [img]
        if self.case.control == "saturation" and len(self.tails) == 2:
            for f in range(2):
                y = np.asarray(x, dtype=float).copy()
                y[2 * (2 + f): 2 * (3 + f)] *= -1.0
                out.append(y)
        return out

    def time_series(self, x: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """First-order approximation u_o(t) = p_o cos(omega t) + q_o sin(omega t), shape (m, len(t))."""
        omega_t, omega_f = self.response_frequency_rad_s()
        x = np.asarray(x, dtype=float)
        n_t = len(self.tails)
        omega = np.array([omega_t] * n_t + [omega_f] * (self.n_oscillators - n_t))[:, None]
        t = np.asarray(t_s, dtype=float)[None, :]
        return x[0::2, None] * np.cos(omega * t) + x[1::2, None] * np.sin(omega * t)


def single_tail_forcing(tail: TailParameters, linear_frequency_rad_s: float, detuning_rad_s: float,
                        amplitude_ue: np.ndarray, excitation: str, exciter_force_ue_per_s2_per_g: float = 1.0,
                        linear_gain: float = 0.0, cubic_gain: float = 0.0) -> np.ndarray:
    """Closed-form force-response of one uncoupled tail (eqs. 2.33-2.35 re-derived): F in g for amplitude a.

    Squaring and adding the steady polar equations of one tail (no coupling or the other
    tail clamped; W its linear frequency, nu = omega - W its detuning) gives

    * parametric: ``F = (4 W / eta) sqrt(mu_e(a)^2 + (nu - 3 alpha a^2 / (8 W))^2)``;
    * primary:    ``F_d = 2 W a sqrt(mu_e(a)^2 + (nu - 3 alpha a^2 / (8 W))^2)``, in g via
      ``exciter_force_ue_per_s2_per_g``;

    with the effective damping ``mu_e(a) = mu + 4 mq W a / (3 pi) + G_lin / 2 + 3 G_cub W^2 a^2 / 8``.
    The dissertation's coefficients c1..c4 of eq. 2.35 follow by expanding the square.
    """
    a = np.asarray(amplitude_ue, dtype=float)
    W = linear_frequency_rad_s
    damping = (tail.linear_damping_per_s + 4.0 * tail.quadratic_damping_per_ue * W * a / (3.0 * math.pi)
               + 0.5 * linear_gain + 0.375 * cubic_gain * W * W * a * a)
    detuning = detuning_rad_s - 3.0 * tail.cubic_stiffness_per_s2_ue2 * a * a / (8.0 * W)
    root = np.sqrt(damping * damping + detuning * detuning)
    if excitation == "parametric":
        return 4.0 * W * root / tail.parametric_gain_per_s2_g
    if excitation == "primary":
        return 2.0 * W * a * root / exciter_force_ue_per_s2_per_g
    raise ConfigError(f"excitation {excitation!r} is unknown; accepted: parametric, primary")


def duffing_backbone_rad_s(cubic_stiffness: float, linear_frequency_rad_s: float, amplitude_ue: np.ndarray):
    """Backbone of the primary resonance of a Duffing tail: nu(a) = 3 alpha a^2 / (8 W), rad/s."""
    a = np.asarray(amplitude_ue, dtype=float)
    return 3.0 * cubic_stiffness * a * a / (8.0 * linear_frequency_rad_s)


def duffing_folds(cubic_stiffness: float, linear_frequency_rad_s: float, damping_per_s: float,
                  force_ue_per_s2: float) -> list[tuple[float, float]]:
    """Saddle-node points (detuning rad/s, amplitude ue) of the Duffing primary resonance, analytically.

    With kappa = 3 alpha / (8 W) and f = F / (2 W) the frequency response is
    a^2 ((nu - kappa a^2)^2 + mu^2) = f^2, i.e. nu = kappa a^2 +/- s with s = sqrt(f^2/a^2 - mu^2).
    A fold is where d nu / d a = 0: 2 kappa a = +/- f^2 / (a^3 s), on the branch bent towards the
    backbone (the sign of kappa). Squaring gives, for x = a^2, the quartic
    4 kappa^2 mu^2 x^4 - 4 kappa^2 f^2 x^3 + f^4 = 0. Returns its admissible roots, sorted by detuning.
    """
    kappa = 3.0 * cubic_stiffness / (8.0 * linear_frequency_rad_s)
    f = force_ue_per_s2 / (2.0 * linear_frequency_rad_s)
    mu = damping_per_s
    roots = np.roots([4.0 * kappa**2 * mu**2, -4.0 * kappa**2 * f**2, 0.0, 0.0, f**4])
    folds = []
    for x in roots:
        if abs(x.imag) > 1e-9 * abs(x) or x.real <= 0.0:
            continue
        x = x.real
        a = math.sqrt(x)
        s2 = f * f / x - mu * mu
        if s2 < 0.0:
            continue
        # The sign of the root is the one making d nu / d a = 0: 2 kappa a = +/- f^2 / (a^3 s).
        s = math.copysign(math.sqrt(s2), kappa)
        folds.append((kappa * x + s, a))
    return sorted(folds)
