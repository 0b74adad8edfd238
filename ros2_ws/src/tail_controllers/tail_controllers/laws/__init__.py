"""Per-tail control laws, ROS-free and discrete-time: one ``step(sample)`` per sample, state kept in the law.

Every law is written in the model units of docs/model.md (strain u in ue,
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
``neural``                K C(u_k, u_(k-1))           u_(k-1) (:mod:`tail_controllers.laws.neural`)
``cbc``                   Kp (r - u) + Kd (r' - u')   - (r: Fourier reference, :mod:`tail_controllers.laws.cbc`)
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

from ..settings import ControllerSettings
from .absorbers import ANTI_WINDUP_VOLTAGE_FACTOR, SATURATION_SEED_UE, PositivePositionFeedback, SaturationAbsorber
from .base import ControlLaw, ControlledTail, LawInput
from .cbc import ControlBasedContinuationLaw
from .neural import NeurocontrollerLaw
from .velocity_feedback import CubicVelocityLaw, LinearVelocityLaw, ZeroLaw

__all__ = [
    "ControlledTail",
    "LawInput",
    "ControlLaw",
    "ZeroLaw",
    "LinearVelocityLaw",
    "CubicVelocityLaw",
    "PositivePositionFeedback",
    "SaturationAbsorber",
    "NeurocontrollerLaw",
    "ControlBasedContinuationLaw",
    "LAWS",
    "make_law",
    "SATURATION_SEED_UE",
    "ANTI_WINDUP_VOLTAGE_FACTOR",
]

#: Laws by the name the ``law`` parameter takes.
LAWS = {law.name: law for law in (ZeroLaw, LinearVelocityLaw, CubicVelocityLaw, PositivePositionFeedback,
                                  SaturationAbsorber, NeurocontrollerLaw, ControlBasedContinuationLaw)}


def make_law(name: str, tail: ControlledTail, settings: ControllerSettings) -> ControlLaw:
    """A fresh law ``name`` (one of :data:`LAWS`)."""
    return LAWS[name](tail, settings)
