"""The full ODE of a case, for direct simulation: excitation and continuous-time control laws.

What the modulation equations approximate, integrated exactly (to RK4 accuracy) by the
batch engine ``tail_model.integrator.integrate``: the plant ODE
(``tail_model.model.derivatives``) with the excitation of the case and, through
:class:`LawFeedback`, the control force of the laws of docs/control_laws.md evaluated on the true state
(continuous time, true velocity; the rig's sampled DSP laws with velocity estimation are
``tail_controllers``' business). Every trajectory of a batch may be a different case:
gains, absorber frequencies and excitation are per-trajectory arrays, so a whole census or a
set of sweeps of several cases runs as one batch.

Controller states are ``(u_f right, u_f left, u_f' right, u_f' left)`` for every trajectory
(zero and inert where the case has no absorber). The saturation absorber's filter has the
invariant solution u_f = 0, so a simulation seeds it (:data:`ABSORBER_SEED_UE`), as a real
filter's noise would.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from tail_common.parameters import TAILS, PlantParameters
from tail_model.integrator import Feedback

from .modulation import CaseConfig, ModulationSystem

__all__ = ["ABSORBER_SEED_UE", "LawFeedback", "CaseBatch", "state_from_modulation"]

#: Initial filter displacement of an absorber that starts at rest, ue (leaves u_f = 0).
ABSORBER_SEED_UE = 1e-3


class LawFeedback(Feedback):
    """The four laws of docs/control_laws.md with per-trajectory gains (zero where a law is not used).

    force_i = -G_lin u_i' - G_cub u_i'^3 + G_ppf w_i^2 u_f + 4 G_sat w_i u_f^2
    u_f'' = -2 zeta w_f u_f' - w_f^2 u_f + b_ppf w_f^2 u_i + b_sat 4 w_f u_i u_f

    All coefficient arrays have shape (2, n) (rows right, left); ``absorber_frequency_rad_s``
    may be changed between integrations (frequency tracking during a sweep).
    """

    def __init__(self, plant: PlantParameters, gains: dict, absorber_frequency_rad_s: np.ndarray,
                 damping_ratio: np.ndarray, absorbers: bool):
        self.w = np.array([[plant.tail(t).natural_frequency_rad_s] for t in TAILS])
        #: filter states (u_f right, u_f left, u_f' right, u_f' left) only when a case has absorbers
        self.n_states = 4 if absorbers else 0
        self.set(gains, absorber_frequency_rad_s, damping_ratio)

    def set(self, gains: dict, absorber_frequency_rad_s: np.ndarray, damping_ratio: np.ndarray) -> None:
        """New gains and tuning (the same trajectories)."""
        zero = np.zeros_like(absorber_frequency_rad_s)
        self.linear = gains.get("linear_velocity", zero)
        self.cubic = gains.get("cubic_velocity", zero)
        self.ppf_force = gains.get("ppf", zero) * self.w * self.w
        self.saturation_force = 4.0 * gains.get("saturation", zero) * self.w
        self.ppf_input = (gains.get("ppf", zero) != 0).astype(float)
        self.saturation_input = (gains.get("saturation", zero) != 0).astype(float)
        wf = absorber_frequency_rad_s
        self.filter_damping = 2.0 * damping_ratio * wf
        self.filter_stiffness = wf * wf
        self.ppf_gain_in = self.ppf_input * wf * wf
        self.saturation_gain_in = self.saturation_input * 4.0 * wf
        # Only the laws in use are evaluated (small batches are dominated by per-operation cost).
        self.used = {k: bool(np.any(g != 0)) for k, g in gains.items()}

    def evaluate(self, strain_ue, rate_ue_per_s, states):
        u, v = strain_ue, rate_ue_per_s
        force = np.zeros_like(u)
        if self.used.get("linear_velocity"):
            force -= self.linear * v
        if self.used.get("cubic_velocity"):
            force -= self.cubic * v * v * v
        if not self.n_states:
            return force, states
        uf, vf = states[0:2], states[2:4]
        if self.used.get("ppf"):
            force += self.ppf_force * uf
        if self.used.get("saturation"):
            force += self.saturation_force * uf * uf
        acc = (-self.filter_damping * vf - self.filter_stiffness * uf + self.ppf_gain_in * u
               + self.saturation_gain_in * u * uf)
        return force, np.concatenate([vf, acc])


class CaseBatch:
    """Excitation, feedback and response frequencies of a batch of trajectories, one case each.

    Parameters
    ----------
    plant : PlantParameters
    cases : one CaseConfig per trajectory
    """

    def __init__(self, plant: PlantParameters, cases: Sequence[CaseConfig]):
        self.plant = plant
        self.cases = list(cases)
        n = len(self.cases)
        if n == 0:
            raise ValueError("a batch needs at least one case")
        self.n = n
        self.parametric = np.array([c.excitation == "parametric" for c in self.cases])
        self.has_feedback = any(c.control != "none" for c in self.cases)
        self.has_absorbers = any(c.has_absorbers for c in self.cases)
        self.feedback = None
        self.phase_rad = np.zeros(n)      # phase of the excitation at t_ref_s (continuous across steps)
        self.t_ref_s = 0.0
        self._set_cases(self.cases)

    def _set_cases(self, cases: Sequence[CaseConfig]) -> None:
        n = self.n
        self.amplitude_g = np.array([c.amplitude_g for c in cases])
        self.omega_rad_s = 2.0 * math.pi * np.array([c.frequency_hz for c in cases])
        self.tau_rad = np.array([c.exciter_phase_rad for c in cases]).T  # (2, n)
        gains = {law: np.zeros((2, n)) for law in ("linear_velocity", "cubic_velocity", "ppf", "saturation")}
        wf = np.ones((2, n))
        zeta = np.zeros((2, n))
        for j, c in enumerate(cases):
            rows = {"both": (0, 1), "right": (0,), "left": (1,)}[c.controlled_tails]
            if c.control != "none":
                for r in rows:
                    if TAILS[r] != c.clamped_tail:
                        gains[c.control][r, j] = c.gain
            if c.has_absorbers:
                system = ModulationSystem(self.plant, c)
                for r in c.free_tails:
                    wf[r, j] = system.absorber_frequency_rad_s(r)
                    zeta[r, j] = c.absorber_damping_ratio
        self.cases = list(cases)
        exciter = self.plant.exciter_force_ue_per_s2_per_g
        self._shaker_g = np.where(self.parametric, self.amplitude_g, 0.0)
        self._exciter = np.where(self.parametric, 0.0, exciter * self.amplitude_g)
        if not self.has_feedback:
            self.feedback = None
        elif getattr(self, "feedback", None) is None:
            self.feedback = LawFeedback(self.plant, gains, wf, zeta, absorbers=self.has_absorbers)
        else:
            self.feedback.set(gains, wf, zeta)

    def retune(self, cases: Sequence[CaseConfig], t_s: float) -> None:
        """Switch every trajectory to its new case at time ``t_s``, keeping the excitation phase continuous."""
        self.phase_rad = self.phase_rad + self.omega_rad_s * (t_s - self.t_ref_s)
        self.t_ref_s = t_s
        self._set_cases(cases)

    def forcing(self, t_s):
        """(base_accel_g, force_1, force_2) of every trajectory at ``t_s`` (arrays of shape (n,))."""
        phase = self.omega_rad_s * (t_s - self.t_ref_s) + self.phase_rad
        return (self._shaker_g * np.cos(phase), self._exciter * np.cos(phase + self.tau_rad[0]),
                self._exciter * np.cos(phase + self.tau_rad[1]))

    def response_frequencies_rad_s(self) -> tuple[np.ndarray, np.ndarray]:
        """(tails, absorbers) response frequency of every trajectory, rad/s (the modulation frames)."""
        tails = np.where(self.parametric, 0.5, 1.0) * self.omega_rad_s
        ppf = np.array([c.control == "ppf" for c in self.cases])
        return tails, np.where(ppf, 1.0, 0.5) * self.omega_rad_s

    def initial_controller_states(self) -> np.ndarray:
        """Controller states at rest, shape (4, n), with the saturation filters seeded (zero rows without absorbers)."""
        states = np.zeros((4 if self.has_absorbers else 0, self.n))
        for j, c in enumerate(self.cases):
            if c.control == "saturation":
                for r in c.free_tails:
                    states[r, j] = ABSORBER_SEED_UE
        return states

    def n_oscillators(self) -> int:
        """Oscillators reported per trajectory: two tails, plus two absorbers if any case has them."""
        return 4 if any(c.has_absorbers for c in self.cases) else 2


def state_from_modulation(system: ModulationSystem, x: np.ndarray) -> np.ndarray:
    """Full-ODE state at t = 0 of the first-order solution u = p cos(omega t) + q sin(omega t).

    Returns (u1, v1, u2, v2, u_f right, u_f left, u_f' right, u_f' left) with v = omega q; a
    clamped tail and absent absorbers are 0.
    """
    x = np.asarray(x, dtype=float)
    omega_t, omega_f = system.response_frequency_rad_s()
    out = np.zeros(8)
    for o, tail in enumerate(system.tails):
        out[2 * tail], out[2 * tail + 1] = x[2 * o], omega_t * x[2 * o + 1]
        if system.case.has_absorbers:
            f = len(system.tails) + o
            out[4 + tail], out[6 + tail] = x[2 * f], omega_f * x[2 * f + 1]
    return out
