"""Periodic responses of the forced plant ODE by shooting, continued in one tail's response amplitude.

The full ODE of ``tail_model.model`` (no first-order averaging: cubic stiffness,
quadratic damping, coupling and every harmonic as the plant integrates them),
forced either by the exciter PZTs (primary resonance, ``d_i = F K_e g_i cos(Omega t +
tau_i)``, response at Omega) or by the shaker (principal parametric resonance,
``ab = F cos(Omega t)``, response at Omega / 2). It is the model side of
control-based continuation (``cbc_comparison``): the branch is parameterised
the way the experiment parameterises it, by the fundamental amplitude ``A`` of
one tail's response at the response frequency, with the forcing amplitude ``F``
an unknown. A force-response curve ``F(A)`` at a fixed frequency has no fold in
``A`` (its folds are extrema of ``F``), so a grid in ``A`` traces the S-curve
through both folds and its unstable middle branch without arclength steps.

Method (an independent check of the full-ODE continuation of issue 13, which is
built elsewhere on harmonic balance): single shooting over one response period
``T`` with the rig's own RK4 (``tail_model.integrator.integrate``, ``steps_per_period``
steps). Unknowns: the free tails' state at the period's start (the excitation's
phase 0) and ``F``; equations: ``x(T) - x(0) = 0`` and ``|U_1| - A = 0``, ``U_1`` the
fundamental's Fourier coefficient of the tail's strain over the period
(rectangle rule on the uniform grid: exact for every harmonic below
``steps_per_period / 2``). Newton with a finite-difference Jacobian; all its
columns are integrated as one batch. Its state block is the monodromy matrix,
whose eigenvalues are the Floquet multipliers: the orbit is stable when all lie
inside the unit circle. ``dF/dA`` along the branch follows from the same
Jacobian (implicit differentiation); folds are its sign changes, located by
Brent's method on ``A``.

Tested against the exact steady response and Floquet multipliers of the linear plant
(``test/test_periodic_orbits.py``), against long-time simulation of the rig at stable points
(the open-loop sweep) and against control-based continuation on the simulated rig, unstable
points included (``test/test_cbc.py``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
from scipy.optimize import brentq

from tail_common.errors import ConfigError, ConvergenceError
from tail_common.parameters import TAILS, PlantParameters, tail_index
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients

__all__ = ["ForcedCase", "PeriodicOrbit", "AmplitudeBranch", "orbit_at_amplitude", "orbit_at_forcing",
           "trace_amplitude_branch", "settled_orbit", "orbit_guess", "EXCITATIONS"]

#: ``primary``: the exciter PZTs, response at the excitation frequency; ``parametric``: the shaker, response at half.
EXCITATIONS = ("primary", "parametric")


@dataclasses.dataclass(frozen=True)
class ForcedCase:
    """The forced, uncontrolled plant at one excitation frequency.

    Attributes
    ----------
    excitation : ``primary`` (exciter PZTs, ``F`` in the exciter's quoted g) or ``parametric`` (shaker, g)
    frequency_hz : excitation frequency Omega / 2 pi
    exciter_gain : (right, left) drive of each tail's exciter per unit F (primary)
    exciter_phase_rad : (right, left) tau_i of each exciter (primary)
    clamped_tail : tail held fixed (``none``, ``right``, ``left``)
    tail : the tail whose fundamental amplitude parameterises a branch
    steps_per_period : RK4 steps over one response period
    """

    excitation: str
    frequency_hz: float
    exciter_gain: tuple[float, float] = (1.0, 1.0)
    exciter_phase_rad: tuple[float, float] = (0.0, 0.0)
    clamped_tail: str = "none"
    tail: str = "right"
    steps_per_period: int = 256

    def __post_init__(self) -> None:
        if self.excitation not in EXCITATIONS:
            raise ConfigError(f"excitation = {self.excitation!r}; accepted: {', '.join(EXCITATIONS)}")
        if not (math.isfinite(self.frequency_hz) and self.frequency_hz > 0.0):
            raise ConfigError(f"frequency_hz = {self.frequency_hz!r} must be > 0")
        if self.clamped_tail not in ("none",) + TAILS:
            raise ConfigError(f"clamped_tail = {self.clamped_tail!r}; accepted: none, right, left")
        tail_index(self.tail)
        if self.tail == self.clamped_tail:
            raise ConfigError(f"tail = {self.tail!r} is the clamped tail; parameterise by a free tail")
        if self.steps_per_period < 16:
            raise ConfigError(f"steps_per_period = {self.steps_per_period} must be >= 16")

    @property
    def response_frequency_hz(self) -> float:
        """Frequency of the response's fundamental: Omega (primary) or Omega / 2 (parametric)."""
        return self.frequency_hz if self.excitation == "primary" else 0.5 * self.frequency_hz

    @property
    def period_s(self) -> float:
        """Period of the response."""
        return 1.0 / self.response_frequency_hz

    @property
    def free_components(self) -> tuple[int, ...]:
        """Indices into (u1, v1, u2, v2) of the tails that move."""
        return tuple(j for i, name in enumerate(TAILS) if name != self.clamped_tail for j in (2 * i, 2 * i + 1))


@dataclasses.dataclass(frozen=True)
class PeriodicOrbit:
    """One periodic response of the forced ODE.

    Attributes
    ----------
    forcing_g : F (exciter 'g' or base acceleration g)
    state0 : (u1, v1, u2, v2) at excitation phase 0 (ue, ue/s)
    coefficients_ue : (2,) complex fundamental of each tail, ``u ~ Re(c exp(i w t))`` (t from the period's start)
    multipliers : Floquet multipliers (eigenvalues of the monodromy matrix), largest modulus first
    slope_g_per_ue : dF/dA along the amplitude branch (None for an orbit at fixed forcing)
    """

    forcing_g: float
    state0: tuple[float, float, float, float]
    coefficients_ue: np.ndarray
    multipliers: np.ndarray
    slope_g_per_ue: float | None = None

    @property
    def amplitude_ue(self) -> tuple[float, float]:
        """Fundamental amplitude of (right, left), ue."""
        return float(abs(self.coefficients_ue[0])), float(abs(self.coefficients_ue[1]))

    @property
    def stable(self) -> bool:
        """All Floquet multipliers inside the unit circle."""
        return bool(np.max(np.abs(self.multipliers)) < 1.0)


@dataclasses.dataclass(frozen=True)
class AmplitudeBranch:
    """Orbits on a grid of one tail's amplitude, and the folds (extrema of F) between them."""

    case: ForcedCase
    orbits: tuple[PeriodicOrbit, ...]
    folds: tuple[PeriodicOrbit, ...]

    @property
    def amplitude_ue(self) -> np.ndarray:
        """(n, 2) fundamental amplitudes (right, left)."""
        return np.array([o.amplitude_ue for o in self.orbits])

    @property
    def forcing_g(self) -> np.ndarray:
        """(n,) forcing of each orbit."""
        return np.array([o.forcing_g for o in self.orbits])

    @property
    def stable(self) -> np.ndarray:
        """(n,) stability of each orbit."""
        return np.array([o.stable for o in self.orbits])


class _Shooter:
    """Batch shooting map of one case: x0 (free components) and F -> x(T), the tail's fundamental."""

    def __init__(self, params: PlantParameters, case: ForcedCase):
        self.params = params
        self.case = case
        clamped = () if case.clamped_tail == "none" else (case.clamped_tail,)
        self.coefficients = ModelCoefficients.from_parameters(params, clamped)
        self.free = list(case.free_components)
        self.n = len(self.free)
        self.omega = 2.0 * math.pi * case.response_frequency_hz
        self.h = case.period_s / case.steps_per_period
        t = np.arange(case.steps_per_period) * self.h
        self.basis = np.exp(-1j * self.omega * t) * (2.0 / case.steps_per_period)
        # Scales making the unknowns comparable: ue for strains, ue/s divided by w for rates.
        self.scale = np.array([1.0 if j % 2 == 0 else self.omega for j in self.free])

    def forcing(self, forcing_g: np.ndarray):
        """forcing(t) of the ODE for F (a float: one trajectory; an array: a batch)."""
        w = 2.0 * math.pi * self.case.frequency_hz
        f = forcing_g if isinstance(forcing_g, float) else np.asarray(forcing_g, dtype=float)
        if self.case.excitation == "parametric":
            zero = 0.0 * f
            return lambda t: (f * math.cos(w * t), zero, zero)
        k = self.params.exciter_force_ue_per_s2_per_g
        (g1, g2), (p1, p2) = self.case.exciter_gain, self.case.exciter_phase_rad
        return lambda t: (0.0 * f, k * g1 * f * math.cos(w * t + p1), k * g2 * f * math.cos(w * t + p2))

    def run(self, x0: np.ndarray, forcing_g: np.ndarray):
        """x0 (m, n) free components and F (m,) -> (x(T) (m, n), complex fundamentals (m, 2))."""
        m = x0.shape[0]
        full = np.zeros((4, m))
        full[self.free] = x0.T
        traj = integrate(self.coefficients, tuple(full), 0.0, self.case.period_s, self.h, self.forcing(forcing_g))
        u = traj.state[:-1][:, (0, 2), :]  # (steps, 2, m), the period's samples without the repeated end
        fundamentals = np.einsum("s,stm->mt", self.basis, u)
        return traj.final_state[self.free].T, fundamentals

    def full_state(self, x0: np.ndarray) -> tuple[float, float, float, float]:
        full = np.zeros(4)
        full[self.free] = x0
        return tuple(float(v) for v in full)


def _newton(shooter: _Shooter, x0: np.ndarray, forcing_g: float, amplitude_ue: float | None, *,
            tol: float, max_iter: int):
    """Newton on the shooting equations; F is an unknown when ``amplitude_ue`` is given.

    Returns (x0, F, fundamentals, monodromy, jacobian) at the solution.
    """
    tail = tail_index(shooter.case.tail)
    n = shooter.n
    with_f = amplitude_ue is not None
    unknowns = n + int(with_f)
    z = np.r_[x0 / shooter.scale, forcing_g] if with_f else x0 / shooter.scale
    size = max(abs(amplitude_ue or 0.0), float(np.max(np.abs(z[:n]))), 1.0)
    for iteration in range(max_iter + 1):
        steps = np.full(unknowns, 1e-6 * size)
        if with_f:
            steps[n] = 1e-7 * max(abs(z[n]), 1e-3)
        batch = np.tile(z, (unknowns + 1, 1))
        batch[1:] += np.diag(steps)
        xs = batch[:, :n] * shooter.scale
        fs = batch[:, n] if with_f else np.full(unknowns + 1, forcing_g)
        end, fund = shooter.run(xs, fs)
        residual = (end - xs) / shooter.scale
        if with_f:
            residual = np.column_stack([residual, np.abs(fund[:, tail]) - amplitude_ue])
        jac = ((residual[1:] - residual[0]) / steps[:, None]).T
        r0 = residual[0]
        if float(np.max(np.abs(r0))) <= tol * size:
            # d x(T) / d x(0) in the scaled variables (similar to the unscaled matrix: same multipliers)
            monodromy = ((end[1:n + 1] - end[0]) / shooter.scale).T / steps[:n]
            x_sol = z[:n] * shooter.scale
            return x_sol, float(z[n]) if with_f else forcing_g, fund[0], monodromy, jac
        if iteration == max_iter:
            break
        try:
            dz = np.linalg.solve(jac, -r0)
        except np.linalg.LinAlgError:
            break
        z = z + dz
        if not np.all(np.isfinite(z)):
            break
    raise ConvergenceError(f"shooting did not converge ({shooter.case.excitation}, "
                           f"{shooter.case.frequency_hz:g} Hz, A = {amplitude_ue}, F = {forcing_g:g})")


def _orbit(shooter: _Shooter, x0, forcing_g, fund, monodromy, jac, with_slope: bool) -> PeriodicOrbit:
    multipliers = np.linalg.eigvals(monodromy)
    multipliers = multipliers[np.argsort(-np.abs(multipliers))]
    slope = None
    if with_slope:
        rhs = np.zeros(jac.shape[0])
        rhs[-1] = 1.0  # d/dA of (|U1| - A) = 0
        slope = float(np.linalg.solve(jac, rhs)[-1])
    return PeriodicOrbit(float(forcing_g), shooter.full_state(x0), np.asarray(fund, dtype=complex), multipliers,
                         slope)


def orbit_at_amplitude(params: PlantParameters, case: ForcedCase, amplitude_ue: float,
                       guess: PeriodicOrbit | None = None, *, tol: float = 1e-10,
                       max_iter: int = 30) -> PeriodicOrbit:
    """The orbit whose ``case.tail`` has fundamental amplitude ``amplitude_ue``, and its forcing F.

    ``guess`` None: the linear plant's response scaled to the amplitude (primary), or
    :class:`ConfigError` (parametric: start from :func:`settled_orbit`).
    """
    shooter = _Shooter(params, case)
    if guess is None:
        guess = _linear_guess(params, case, amplitude_ue)
    x0 = np.array(guess.state0)[shooter.free]
    x0, f, fund, mono, jac = _newton(shooter, x0, guess.forcing_g, amplitude_ue, tol=tol, max_iter=max_iter)
    return _orbit(shooter, x0, f, fund, mono, jac, True)


def orbit_at_forcing(params: PlantParameters, case: ForcedCase, forcing_g: float, guess: PeriodicOrbit, *,
                     tol: float = 1e-10, max_iter: int = 30) -> PeriodicOrbit:
    """The orbit at forcing ``forcing_g`` nearest ``guess`` (Newton on the state only)."""
    shooter = _Shooter(params, case)
    x0 = np.array(guess.state0)[shooter.free]
    x0, f, fund, mono, jac = _newton(shooter, x0, forcing_g, None, tol=tol, max_iter=max_iter)
    return _orbit(shooter, x0, f, fund, mono, jac, False)


def settled_orbit(params: PlantParameters, case: ForcedCase, forcing_g: float,
                  state0: Sequence[float] = (1.0, 0.0, 1.0, 0.0), settle_periods: int = 2000) -> PeriodicOrbit:
    """The stable orbit a trajectory from ``state0`` settles on (integrated, then refined by Newton)."""
    shooter = _Shooter(params, case)
    end = integrate(shooter.coefficients, tuple(float(v) for v in state0), 0.0, settle_periods * case.period_s,
                    shooter.h, shooter.forcing(float(forcing_g)), record_every=case.steps_per_period)
    if end.escaped:
        raise ConvergenceError(f"the trajectory from {tuple(state0)} escaped at {end.escaped_at_s:.2f} s")
    probe = PeriodicOrbit(forcing_g, tuple(float(v) for v in end.final_state), np.zeros(2, complex), np.zeros(0))
    return orbit_at_forcing(params, case, forcing_g, probe)


def _linear_guess(params: PlantParameters, case: ForcedCase, amplitude_ue: float) -> PeriodicOrbit:
    """Primary: the linear (cubic and quadratic terms dropped) steady response, scaled to ``amplitude_ue``."""
    if case.excitation != "primary":
        raise ConfigError("a parametric branch needs a starting orbit (settled_orbit); the linear plant has none")
    w = 2.0 * math.pi * case.frequency_hz
    c = ModelCoefficients.from_parameters(params)
    stiffness = np.array([[c.stiffness_1, -c.coupling], [-c.coupling, c.stiffness_2]], dtype=complex)
    damping = np.diag([c.two_mu_1, c.two_mu_2])
    dynamic = stiffness - w * w * np.eye(2) + 1j * w * damping
    force = params.exciter_force_ue_per_s2_per_g * np.array(case.exciter_gain) * np.exp(
        1j * np.array(case.exciter_phase_rad))
    free = [i for i, name in enumerate(TAILS) if name != case.clamped_tail]
    x = np.zeros(2, complex)
    x[free] = np.linalg.solve(dynamic[np.ix_(free, free)], force[free])
    i = tail_index(case.tail)
    scale = amplitude_ue / abs(x[i])
    x *= scale
    state = (x[0].real, -w * x[0].imag, x[1].real, -w * x[1].imag)
    return PeriodicOrbit(float(scale), tuple(float(v) for v in state), x, np.zeros(0))


def trace_amplitude_branch(params: PlantParameters, case: ForcedCase, amplitudes_ue: Sequence[float],
                           start: PeriodicOrbit | None = None, *, locate_folds: bool = True) -> AmplitudeBranch:
    """Orbits at each amplitude of ``amplitudes_ue`` (in order), each Newton started from the previous ones.

    The predictor extrapolates the last two orbits' states and forcing linearly in A. Folds
    (sign changes of dF/dA) between grid points are located by Brent's method to 1e-9 ue.
    """
    orbits: list[PeriodicOrbit] = []
    amps = [float(a) for a in amplitudes_ue]
    for a in amps:
        guess = start if not orbits else _predict(orbits, amps[:len(orbits)], a)
        orbits.append(orbit_at_amplitude(params, case, a, guess))
    folds = []
    if locate_folds:
        for j in range(len(orbits) - 1):
            s0, s1 = orbits[j].slope_g_per_ue, orbits[j + 1].slope_g_per_ue
            if s0 * s1 < 0.0:
                cache: dict[float, PeriodicOrbit] = {}

                def slope(a, j=j, cache=cache):
                    cache[a] = orbit_at_amplitude(params, case, a, _predict(orbits[:j + 1], amps[:j + 1], a))
                    return cache[a].slope_g_per_ue

                a_fold = brentq(slope, amps[j], amps[j + 1], xtol=1e-9)
                folds.append(cache.get(a_fold) or orbit_at_amplitude(params, case, a_fold, orbits[j]))
    return AmplitudeBranch(case, tuple(orbits), tuple(folds))


def _predict(orbits: Sequence[PeriodicOrbit], amps: Sequence[float], a: float) -> PeriodicOrbit:
    last = orbits[-1]
    if len(orbits) < 2:
        return last
    prev = orbits[-2]
    s = (a - amps[-1]) / (amps[-1] - amps[-2])
    state = tuple(x1 + s * (x1 - x0) for x0, x1 in zip(prev.state0, last.state0))
    return PeriodicOrbit(last.forcing_g + s * (last.forcing_g - prev.forcing_g), state, last.coefficients_ue,
                         last.multipliers)


def orbit_guess(case: ForcedCase, forcing_g: float, fundamentals_ue: Sequence[complex]) -> PeriodicOrbit:
    """A starting guess from each tail's complex fundamental ``u ~ Re(c exp(i w t))`` (t from excitation phase 0).

    A measured orbit (e.g. a continuation's point, whose phasors are written in the same
    rig-time frame as the excitation) starts Newton next to the model's orbit.
    """
    w = 2.0 * math.pi * case.response_frequency_hz
    c = np.asarray(fundamentals_ue, dtype=complex)
    state = (c[0].real, -w * c[0].imag, c[1].real, -w * c[1].imag)
    return PeriodicOrbit(float(forcing_g), tuple(float(v) for v in state), c, np.zeros(0))
