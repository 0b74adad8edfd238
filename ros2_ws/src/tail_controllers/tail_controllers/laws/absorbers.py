"""Second-order absorbers: positive position feedback (ch. 6) and the saturation absorber (ch. 7).

See the package docstring (:mod:`tail_controllers.laws`) for the reading of the dissertation's equations.
"""

from __future__ import annotations

import math

from ..filters import oscillator_step
from ..frequency_tracking import tuned_frequency_rad_s
from ..settings import ControllerSettings
from .base import ControlLaw, ControlledTail, LawInput

__all__ = ["PositivePositionFeedback", "SaturationAbsorber", "SATURATION_SEED_UE", "ANTI_WINDUP_VOLTAGE_FACTOR"]

#: Smallest amplitude of the saturation absorber's filter (ue): the "noise" that lets it start.
SATURATION_SEED_UE = 1.0e-3
#: The saturation filter's amplitude is limited where its command reaches this multiple of the voltage limit.
ANTI_WINDUP_VOLTAGE_FACTOR = 2.0


class _AbsorberLaw(ControlLaw):
    """Shared state of the two second-order absorbers: filter coordinate, rate, previous input."""

    #: w_f per tracked response frequency: 1 for PPF, 1/2 for the saturation absorber.
    ratio = 1.0
    settings_name = ""

    def __init__(self, tail: ControlledTail, settings: ControllerSettings):
        self._x = 0.0
        self._xd = 0.0
        self._u_previous: float | None = None
        self._w = 0.0
        super().__init__(tail, settings)

    def configure(self, settings: ControllerSettings) -> None:
        self.absorber = getattr(settings, self.settings_name)

    def reset(self) -> None:
        self._x = self._xd = 0.0
        self._u_previous = None

    def _integrate(self, sample: LawInput, input_per_w2: float, coupling_per_w: float) -> float:
        """Retune to w_f, then integrate ``u_f'' + 2 zeta w_f u_f' + (w_f^2 - c u) u_f = b u`` over the sample.

        ``b = input_per_w2 w_f^2`` and ``c = coupling_per_w w_f`` for the tuned
        w_f. Returns w_f (rad/s).
        """
        w = tuned_frequency_rad_s(self.absorber, self.ratio, sample.excitation_response_hz,
                                  sample.estimated_response_hz)
        u1 = sample.strain_ue
        u0 = u1 if self._u_previous is None else self._u_previous
        self._x, self._xd = oscillator_step(self._x, self._xd, sample.period_s, w, self.absorber.damping_ratio,
                                            input_per_w2 * w * w, coupling_per_w * w, u0, u1)
        self._u_previous = u1
        self._w = w
        return w

    @property
    def filter_frequency_hz(self) -> float | None:
        return self._w / (2.0 * math.pi) if self._w else None

    @property
    def filter_state(self) -> tuple[float, float]:
        """(u_f in ue, u_f' in ue/s)."""
        return self._x, self._xd


class PositivePositionFeedback(_AbsorberLaw):
    """Positive position feedback (ch. 6), eqs 6.1-6.4 with p_i = G w_i^2, p_3 = w_f^2.

    Filter ``u_f'' + 2 zeta w_f u_f' + w_f^2 u_f = w_f^2 u`` driven by the
    measured strain; force ``G w_i^2 u_f``, so ``V = G w_i^2 u_f / K``.
    """

    name = "ppf"
    ratio = 1.0
    settings_name = "ppf"

    def step(self, sample: LawInput) -> float:
        self._integrate(sample, 1.0, 0.0)
        w_i = self.tail.natural_frequency_rad_s
        return self.absorber.gain * w_i * w_i * self._x / self.tail.actuator_gain_ue_per_s2_v


class SaturationAbsorber(_AbsorberLaw):
    """Saturation-based (quadratic) absorber (ch. 7), eqs 7.1-7.4 with p_i = 4 G w_i, p_3 = 4 w_f.

    Filter ``u_f'' + 2 zeta w_f u_f' + w_f^2 u_f = 4 w_f u u_f`` tuned to half
    the response frequency; force ``4 G w_i u_f^2``, so
    ``V = 4 G w_i u_f^2 / K`` (always >= 0: a DC offset, as the dissertation's
    Fig 7.11 shows). Seeded and anti-windup guarded (module docstring).
    """

    name = "saturation"
    ratio = 0.5
    settings_name = "saturation"

    def __init__(self, tail: ControlledTail, settings: ControllerSettings):
        super().__init__(tail, settings)
        self._x = SATURATION_SEED_UE
        self._dc_block = None

    def reset(self) -> None:
        super().reset()
        self._x = SATURATION_SEED_UE

    def configure(self, settings: ControllerSettings) -> None:
        super().configure(settings)
        g = self.absorber.gain
        self._volts_per_x2 = 4.0 * g * self.tail.natural_frequency_rad_s / self.tail.actuator_gain_ue_per_s2_v
        self._rail = (math.sqrt(ANTI_WINDUP_VOLTAGE_FACTOR * self.tail.voltage_limit_v / self._volts_per_x2)
                      if g > 0.0 else 1.0e6)

    def step(self, sample: LawInput) -> float:
        w = self._integrate(sample, 0.0, 4.0)
        amplitude = math.hypot(self._x, self._xd / w)
        if amplitude > self._rail:
            self._x, self._xd = self._x * self._rail / amplitude, self._xd * self._rail / amplitude
        elif amplitude < SATURATION_SEED_UE:
            scale = SATURATION_SEED_UE / amplitude if amplitude > 0.0 else 0.0
            self._x, self._xd = (self._x * scale, self._xd * scale) if scale else (SATURATION_SEED_UE, 0.0)
        return self._volts_per_x2 * self._x * self._x
