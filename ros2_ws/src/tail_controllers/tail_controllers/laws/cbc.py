"""Control-based continuation's stabilizing feedback: PD tracking of a periodic reference given by Fourier coefficients.

Force on the tail (model units, V = force / K like every law)::

    c(t) = Kp (r(t) - u) + Kd (r'(t) - u')
    r(t) = sum_k  cos_k cos(k w t) + sin_k sin(k w t),     k = 1 .. 5,  w = 2 pi frequency_hz

with ``u`` the measured strain, ``u'`` the velocity estimator's strain rate (the
observer by default; the law never differentiates the strain itself) and ``r'``
the reference's exact derivative. ``t`` is the sample's rig time, so the
reference is phase-locked to a program sine written as ``cos(2 pi f t + phi)``
in rig time (the continuation driver writes its excitation that way). Gains and
coefficients change at once, without a reset (the law has no state): a program
``controller`` event sets a new reference at an exact sample.

Why a plain PD (Sieber & Krauskopf 2008; Barton & Sieber 2013): the feedback only
has to make the orbit with the given reference stable; the outer loop
(:mod:`tail_controllers.cbc_driver`) then moves the reference until the
control's fundamental and harmonics vanish, and a vanishing control is the same
whatever the gains were, so an orbit found that way belongs to the uncontrolled
rig, stable or not. The derivative term is what stabilises the saddle of a
softening tail's middle branch (it adds Kd/2 to the tail's decay rate, here
about 700 times mu); the proportional term stiffens the tail away from the
excitation frequency so that the controlled response is single-valued in the
reference.
"""

from __future__ import annotations

import math

from ..settings import ControllerSettings
from .base import ControlLaw, LawInput

__all__ = ["ControlBasedContinuationLaw"]


class ControlBasedContinuationLaw(ControlLaw):
    """PD feedback on the error to a Fourier reference (module docstring)."""

    name = "cbc"

    def configure(self, settings: ControllerSettings) -> None:
        c = settings.cbc
        self._w = 2.0 * math.pi * c.frequency_hz
        self._kp = c.proportional_gain_per_s2 / self.tail.actuator_gain_ue_per_s2_v
        self._kd = c.derivative_gain_per_s / self.tail.actuator_gain_ue_per_s2_v
        self._terms = tuple((k, a, b) for k, (a, b) in enumerate(c.coefficients_ue(), start=1) if a or b)

    def reference(self, t_s: float) -> tuple[float, float]:
        """(r, r') at rig time ``t_s`` (ue, ue/s)."""
        r = rd = 0.0
        for k, a, b in self._terms:
            wk = k * self._w
            phase = wk * t_s
            c, s = math.cos(phase), math.sin(phase)
            r += a * c + b * s
            rd += wk * (b * c - a * s)
        return r, rd

    def step(self, sample: LawInput) -> float:
        r, rd = self.reference(sample.t_s)
        return self._kp * (r - sample.strain_ue) + self._kd * (rd - sample.velocity_ue_per_s)
