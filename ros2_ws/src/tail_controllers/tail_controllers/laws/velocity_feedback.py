"""Velocity feedback laws (chs. 3 and 5): open loop, linear -G u' and cubic -G u'^3, V = force / K."""

from __future__ import annotations

from ..settings import ControllerSettings
from .base import ControlLaw, LawInput

__all__ = ["ZeroLaw", "LinearVelocityLaw", "CubicVelocityLaw"]


class ZeroLaw(ControlLaw):
    """Open loop: 0 V at every sample (the pass-through controller of the lockstep loop)."""

    name = "zero"

    def step(self, sample: LawInput) -> float:
        return 0.0


class LinearVelocityLaw(ControlLaw):
    """Linear velocity feedback (ch. 5): force ``-G u'``, so ``V = -G u' / K``.

    With the true velocity this adds G/2 to the tail's damping rate mu_i:
    it suppresses primary resonance and, under parametric excitation, only
    raises the threshold ``F`` at which the trivial response is lost.
    """

    name = "linear_velocity"

    def configure(self, settings: ControllerSettings) -> None:
        self._volts_per_velocity = -settings.linear_velocity.gain_per_s / self.tail.actuator_gain_ue_per_s2_v

    def step(self, sample: LawInput) -> float:
        return self._volts_per_velocity * sample.velocity_ue_per_s


class CubicVelocityLaw(ControlLaw):
    """Cubic velocity feedback (chs. 3, 5): force ``-G u'^3``, so ``V = -G u'^3 / K``.

    Averaged over a cycle of u = a cos(w t) the force's fundamental is
    -(3/4) G (w a)^2 u': a damping that grows with amplitude, which limits a
    parametric response whatever F is (ch. 3), and is negligible near the
    trivial response.
    """

    name = "cubic_velocity"

    def configure(self, settings: ControllerSettings) -> None:
        self._volts_per_velocity3 = -settings.cubic_velocity.gain_s_per_ue2 / self.tail.actuator_gain_ue_per_s2_v

    def step(self, sample: LawInput) -> float:
        v = sample.velocity_ue_per_s
        return self._volts_per_velocity3 * v * v * v
