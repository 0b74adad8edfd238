"""Strain-rate estimation from the measured strain, one sample at a time (velocity is not measured).

Both estimators answer the same question: at sample t_k, given the measured
strain up to t_k, what is the tail's true strain rate over the hold interval
that the command computed now will act on? The measured strain is the true
strain delayed by the acquisition low-pass (a 2nd-order 100 Hz Butterworth
on the rig: 7 degrees at 9 Hz) and the command is held over [t_k, t_k+1),
so the target response, per unit of measured strain, is::

    T(jw) = jw exp(jw h / 2) / H_acq(jw)          (h the sample period)

* :class:`LowPassVelocityEstimator` -- the dissertation's method (ch. 5.5.2):
  a plain derivative was unstable at 0.5 ms, so the strain was passed
  through a low-pass filter whose corner sits well below the tail frequency
  (it acts as an integrator, -90 degrees), and "the difference between the
  approximate and the true derivative ... a gain" was accounted for. Here a
  DC-blocking high-pass (so a static strain offset cannot become a velocity)
  feeds a first-order low-pass at ``lowpass_corner_hz``; the estimate is
  ``a y_lp + b y_hp``, with the two real numbers (a, b) solved so that the
  estimator equals T exactly, in gain AND phase, at ``design_frequency_hz``
  (a alone would fix the gain and leave a phase error of about
  atan(w_c / w) minus the acquisition lag). Away from that frequency the
  estimate is an integral, not a derivative: its gain error grows like
  (f_design / f)^2.
* :class:`ObserverVelocityEstimator` -- the alternative: a Luenberger state
  observer of the tail's first mode (u'' = -w_o^2 u + K V, with w_o^2 =
  w_i^2 + k the tail's stiffness with the other tail still, and V the applied
  command, which the controller knows), discretised exactly (zero-order
  hold), corrected by every sample with error poles at
  ``observer_bandwidth_hz`` (damping ratio 0.7). The model is undamped: the
  tails' own damping (0.02 % of critical) is negligible beside the observer's
  correction, and with it a sustained response at w_o -- what a forced tail
  does -- would not be a motion of the model. Its estimate is advanced by the
  acquisition filter's delay at the design frequency plus half a sample (the
  model's own transition matrix) and divided by that filter's gain there. It is exact at the model frequency,
  follows transients within a few milliseconds, and its error away from the
  model frequency is about |f^2 - f_o^2| 2 zeta / (f f_b) instead of the
  low-pass estimator's (f_design / f)^2 - 1.

``frequency_response(frequency_hz)`` gives each estimator's complex response
(velocity per unit of measured strain) for design checks; tests compare it
with T.
"""

from __future__ import annotations

import cmath
import math
from typing import TYPE_CHECKING

import numpy as np

from tail_common.errors import ConfigError

from .filters import FirstOrderFilter
from .settings import VelocitySettings

if TYPE_CHECKING:
    from tail_common.rig_description import Sampling

__all__ = [
    "target_response",
    "LowPassVelocityEstimator",
    "ObserverVelocityEstimator",
    "make_velocity_estimator",
    "OBSERVER_DAMPING_RATIO",
]

#: Damping ratio of the observer's estimation-error poles.
OBSERVER_DAMPING_RATIO = 0.7


def _sensor(sampling: Sampling):
    # scipy is imported where it is used: the controller node must get rclpy's signal handlers installed
    # before the second it takes to load on a busy machine (a SIGTERM at start-up then ends it cleanly).
    from tail_common.acquisition import LowPassFilter

    return LowPassFilter(sampling.acquisition_filter, sampling.sample_rate_hz)


def _scalar(x) -> complex:
    return complex(np.ravel(x)[0])


def target_response(frequency_hz, sampling: Sampling) -> np.ndarray:
    """T(jw): true strain rate half a sample ahead per unit of measured strain (module docstring)."""
    f = np.asarray(frequency_hz, dtype=float)
    w = 2.0 * np.pi * f
    sensor = _sensor(sampling).frequency_response(f).reshape(f.shape)
    return 1j * w * np.exp(0.5j * w / sampling.sample_rate_hz) / sensor


class LowPassVelocityEstimator:
    """The dissertation's low-pass velocity estimate, exact at the design frequency (module docstring)."""

    method = "lowpass"

    def __init__(self, settings: VelocitySettings, sampling: Sampling):
        self.settings = settings
        sample_rate_hz = sampling.sample_rate_hz
        self._high = FirstOrderFilter("high", settings.dc_block_hz, sample_rate_hz)
        self._low = FirstOrderFilter("low", settings.lowpass_corner_hz, sample_rate_hz)
        f = settings.design_frequency_hz
        x = _scalar(self._high.frequency_response(f) * self._low.frequency_response(f))
        y = _scalar(self._high.frequency_response(f))
        t = _scalar(target_response(f, sampling))
        # a x + b y = t, with a and b real.
        self.a, self.b = np.linalg.solve([[x.real, y.real], [x.imag, y.imag]], [t.real, t.imag])
        self.a, self.b = float(self.a), float(self.b)

    def reset(self, strain_ue: float) -> None:
        """The tail at rest at ``strain_ue``: zero velocity."""
        self._high.reset(strain_ue)
        self._low.reset(0.0)

    def update(self, strain_ue: float, applied_voltage_v: float) -> float:
        """Velocity estimate (ue/s) at this sample; the applied voltage is not used."""
        y = self._high(strain_ue)
        return self.a * self._low(y) + self.b * y

    def frequency_response(self, frequency_hz) -> np.ndarray:
        """Estimated velocity per unit of measured strain."""
        hp = self._high.frequency_response(frequency_hz)
        return self.a * hp * self._low.frequency_response(frequency_hz) + self.b * hp


class ObserverVelocityEstimator:
    """Luenberger observer of the tail's first mode (module docstring)."""

    method = "observer"

    def __init__(self, settings: VelocitySettings, sampling: Sampling, actuator_gain_ue_per_s2_v: float):
        import scipy.linalg
        import scipy.signal

        self.settings = settings
        sample_rate_hz = sampling.sample_rate_hz
        h = 1.0 / sample_rate_hz
        w0 = 2.0 * math.pi * settings.observer_frequency_hz
        a = np.array([[0.0, 1.0], [-w0 * w0, 0.0]])
        b = np.array([[0.0], [actuator_gain_ue_per_s2_v]])
        augmented = scipy.linalg.expm(np.block([[a, b], [np.zeros((1, 3))]]) * h)
        ad, bd = augmented[:2, :2], augmented[:2, 2]
        wb = 2.0 * math.pi * settings.observer_bandwidth_hz
        if not wb * h < 1.0:
            raise ConfigError(f"velocity.observer_bandwidth_hz = {settings.observer_bandwidth_hz:g} is too high for "
                              f"{sample_rate_hz:g} Hz sampling; accepted: < {sample_rate_hz / (2 * math.pi):.0f} Hz")
        zeta = OBSERVER_DAMPING_RATIO
        s = wb * complex(-zeta, math.sqrt(1.0 - zeta * zeta))
        poles = [cmath.exp(s * h), cmath.exp(s.conjugate() * h)]
        c = np.array([[1.0, 0.0]])
        # Current-estimator form: the error obeys e_k = (I - L C) Ad e_{k-1}; place its poles.
        gain = scipy.signal.place_poles(ad.T, (c @ ad).T, poles).gain_matrix.T[:, 0]
        w_design = 2.0 * math.pi * settings.design_frequency_hz
        sensor = _scalar(_sensor(sampling).frequency_response(settings.design_frequency_hz))
        self.advance_s = -cmath.phase(sensor) / w_design + 0.5 * h
        out = scipy.linalg.expm(a * self.advance_s)[1] / abs(sensor)
        self._ad = tuple(float(x) for x in ad.ravel())
        self._bd = (float(bd[0]), float(bd[1]))
        self._l = (float(gain[0]), float(gain[1]))
        self._out = (float(out[0]), float(out[1]))
        self._matrices = (ad, bd, gain, out)
        self.period_s = h
        self._u = 0.0
        self._v = 0.0

    def reset(self, strain_ue: float) -> None:
        """The tail at rest at ``strain_ue``."""
        self._u = strain_ue
        self._v = 0.0

    def update(self, strain_ue: float, applied_voltage_v: float) -> float:
        """Velocity estimate (ue/s); ``applied_voltage_v`` is the command held since the previous sample."""
        a11, a12, a21, a22 = self._ad
        u = a11 * self._u + a12 * self._v + self._bd[0] * applied_voltage_v
        v = a21 * self._u + a22 * self._v + self._bd[1] * applied_voltage_v
        innovation = strain_ue - u
        self._u = u + self._l[0] * innovation
        self._v = v + self._l[1] * innovation
        return self._out[0] * self._u + self._out[1] * self._v

    def frequency_response(self, frequency_hz) -> np.ndarray:
        """Estimated velocity per unit of measured strain (no command)."""
        ad, _bd, gain, out = self._matrices
        closed = (np.eye(2) - np.outer(gain, [1.0, 0.0])) @ ad
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        z = np.exp(2j * np.pi * f * self.period_s)
        result = np.empty(f.shape, dtype=complex)
        for i, zi in enumerate(z):
            x = np.linalg.solve(np.eye(2) - closed / zi, gain)
            result[i] = out @ x
        return result.reshape(np.shape(frequency_hz))


def make_velocity_estimator(settings: VelocitySettings, sampling: Sampling, actuator_gain_ue_per_s2_v: float):
    """The estimator ``settings.method`` names, for the rig's ``sampling`` (rate and acquisition filter)."""
    if settings.method == "lowpass":
        return LowPassVelocityEstimator(settings, sampling)
    return ObserverVelocityEstimator(settings, sampling, actuator_gain_ue_per_s2_v)
