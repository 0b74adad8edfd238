"""Per-tail control laws, ROS-free and discrete-time: one ``step(sample)`` per sample, state kept in the law.

Every law is written in the model units of DESIGN.md (strain u in ue,
strain rate in ue/s, forces in ue/s^2, epsilon = 1) and turns its force into
the PZT voltage explicitly through the tail's actuator gain K (the plant
applies the force K V)::

    V = force / K                      K = actuator_gain_ue_per_s2_v, ue/(s^2 V)

========================  ==========================  ==========================================
law (``law`` parameter)   force on tail i             controller state
========================  ==========================  ==========================================
``zero``                  0 (open loop)               -
``linear_velocity``       -G u'                       - (u' from the velocity estimator)
``cubic_velocity``        -G u'^3                     - (u' from the velocity estimator)
``ppf``                   G w_i^2 u_f                 u_f'' + 2 z w_f u_f' + w_f^2 u_f = w_f^2 u
``saturation``            4 G w_i u_f^2               u_f'' + 2 z w_f u_f' + w_f^2 u_f = 4 w_f u u_f
``neural``                K C(u_k, u_(k-1))           u_(k-1) (:mod:`tail_controllers.neural_law`)
========================  ==========================  ==========================================

Reading of the dissertation (eqs 3.1, 5.1, 6.1-6.4, 7.1-7.4; the OCR is
garbled, these are re-derived):

* The absorbers' damping term, printed ``2 eps zeta_3 u_3'``, is read as
  ``2 zeta w_f u_f'`` with zeta a damping *ratio* (the text calls zeta_3,4 =
  0.01 ... 0.3 "damping ratios", as in Goh & Caughey's PPF). A coefficient
  in 1/s instead would only rescale zeta by w_f.
* Saturation absorber: ``p_3 = 4 w_3`` multiplies u u_f, so its unit is
  1/(s^2 ue) with the numerical value of 4 w_f in rad/s, and the filter
  coordinate u_f is in ue. At w_f = W/2 the filter is a Mathieu oscillator
  pumped by the tail at W: it grows once the tail amplitude exceeds
  ``a* = 4 zeta w_f^2 / (4 w_f) = zeta w_f`` (first-order averaging: pump
  depth h = 4 w_f a / w_f^2 against the threshold h = 4 zeta), and then
  holds the tail there -- the saturation phenomenon: whatever the forcing,
  the tail stays at a* and the rest of the energy goes into the filter.
* PPF at w_f = W: u_f = u / (2 j zeta), so the force G w_i^2 u_f is a
  damping force G w_i^2 / (2 zeta W) u': a larger zeta gives less damping
  (the dissertation's "higher absorber damping gives a higher tail
  response"). The static stiffness of tail and filter,
  [[w_i^2 + k, -G w_i^2], [-w_f^2, w_f^2]], loses definiteness at
  G = (w_i^2 + k) / w_i^2 (1.03 for the right tail with the left one held):
  above that gain the loop diverges. With both tails under PPF at the same
  gain, the two-tail stiffness [[w1^2 + k - G w1^2, -k], [-k, w2^2 + k - G w2^2]]
  is singular at G = 1 exactly (only the coupling's rigid mode is left).

Absorber filters are integrated with :func:`tail_controllers.filters.oscillator_step`
and retuned at every sample to the frequency :func:`tail_controllers.frequency_tracking.tuned_frequency_rad_s`
gives. The saturation filter needs two guards a circuit has by nature: its
trivial state u_f = 0 is invariant (nothing could ever start it), so its
amplitude sqrt(u_f^2 + (u_f'/w_f)^2) is kept at least ``SATURATION_SEED_UE``
(the circuit's noise); and while its output cannot reach the tail (law
disabled, actuator saturated) the pumped filter would grow without bound, so
its amplitude is held below the value at which its own command would be
twice the voltage limit (anti-windup, like the circuit's supply rails).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from .filters import oscillator_step
from .frequency_tracking import tuned_frequency_rad_s
from .settings import ControllerSettings

__all__ = [
    "TailModel",
    "LawInput",
    "ControlLaw",
    "ZeroLaw",
    "LinearVelocityLaw",
    "CubicVelocityLaw",
    "PositivePositionFeedback",
    "SaturationAbsorber",
    "LAWS",
    "make_law",
    "SATURATION_SEED_UE",
]

#: Smallest amplitude of the saturation absorber's filter (ue): the "noise" that lets it start.
SATURATION_SEED_UE = 1.0e-3
#: The saturation filter's amplitude is limited where its command reaches this multiple of the voltage limit.
ANTI_WINDUP_VOLTAGE_FACTOR = 2.0


@dataclasses.dataclass(frozen=True)
class TailModel:
    """What a law knows of its tail: w_i (rad/s), K (ue/(s^2 V)), voltage limit (V), name, sample rate (Hz)."""

    natural_frequency_rad_s: float
    actuator_gain_ue_per_s2_v: float
    voltage_limit_v: float
    tail: str = ""
    sample_rate_hz: float = 0.0


class LawInput(NamedTuple):
    """One sample as a law sees it.

    ``excitation_response_hz``: response frequency from the excitation
    generator (None when unknown); ``estimated_response_hz``: from the
    tracker (None until locked).
    """

    t_s: float
    period_s: float
    strain_ue: float
    velocity_ue_per_s: float
    excitation_response_hz: float | None
    estimated_response_hz: float | None


class ControlLaw:
    """Interface: ``step(sample) -> voltage_v`` once per sample, in order; ``configure`` keeps the state."""

    name = "abstract"

    def __init__(self, tail: TailModel, settings: ControllerSettings):
        self.tail = tail
        self.configure(settings)

    def configure(self, settings: ControllerSettings) -> None:
        """Take new gains, damping or tuning without resetting the state."""

    def step(self, sample: LawInput) -> float:
        """Voltage (V) answering ``sample``."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget all state."""

    @property
    def filter_frequency_hz(self) -> float | None:
        """Current absorber frequency w_f / 2 pi, None for laws without a filter."""
        return None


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


class _AbsorberLaw(ControlLaw):
    """Shared state of the two second-order absorbers: filter coordinate, rate, previous input."""

    #: w_f per tracked response frequency: 1 for PPF, 1/2 for the saturation absorber.
    ratio = 1.0
    settings_name = ""

    def __init__(self, tail: TailModel, settings: ControllerSettings):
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

    def __init__(self, tail: TailModel, settings: ControllerSettings):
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


from .neural_law import NeurocontrollerLaw  # noqa: E402 (it subclasses ControlLaw, defined above)

#: Laws by the name the ``law`` parameter takes.
LAWS = {law.name: law for law in (ZeroLaw, LinearVelocityLaw, CubicVelocityLaw, PositivePositionFeedback,
                                  SaturationAbsorber, NeurocontrollerLaw)}


def make_law(name: str, tail: TailModel, settings: ControllerSettings) -> ControlLaw:
    """A fresh law ``name`` (one of :data:`LAWS`)."""
    return LAWS[name](tail, settings)
