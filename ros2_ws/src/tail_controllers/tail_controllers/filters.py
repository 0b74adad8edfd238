"""Discrete filters the controller runs one sample at a time (plain floats: microseconds per call).

* :class:`FirstOrderFilter` -- first-order low- or high-pass by the bilinear
  transform, pre-warped at its corner (velocity estimation, the frequency
  tracker's pre-filter).
* :func:`oscillator_step` -- one sample of the absorbers' second-order filter
  ``x'' + 2 zeta w x' + (w^2 - c u(t)) x = b u(t)``, integrated with classic
  RK4 over the sample with the input ``u`` interpolated linearly between the
  previous and the current measured strain (first-order hold). Linear
  interpolation keeps the filter output at t_k a function of the strain at
  t_k (no extra sample of delay), and integrating the ODE rather than
  designing a fixed difference equation lets the filter be retuned at every
  sample (frequency tracking) and carry the saturation absorber's
  multiplicative coupling ``c u x`` exactly. At w h = 0.03 (9 Hz at 2 kHz)
  RK4's error per step is ~1e-11 of the amplitude.
"""

from __future__ import annotations

import math

import numpy as np

from tail_common.errors import ConfigError

__all__ = ["FirstOrderFilter", "oscillator_step"]


class FirstOrderFilter:
    """First-order low- or high-pass; ``y_k = b0 x_k + b1 x_{k-1} - a1 y_{k-1}``."""

    def __init__(self, kind: str, corner_hz: float, sample_rate_hz: float):
        if not 0.0 < corner_hz < 0.5 * sample_rate_hz:
            raise ConfigError(f"filter corner {corner_hz:g} Hz must be above 0 and below Nyquist "
                              f"({0.5 * sample_rate_hz:g} Hz)")
        c = math.tan(math.pi * corner_hz / sample_rate_hz)
        if kind == "low":
            self.b0 = self.b1 = c / (1.0 + c)
        elif kind == "high":
            self.b0, self.b1 = 1.0 / (1.0 + c), -1.0 / (1.0 + c)
        else:
            raise ValueError(f"kind must be 'low' or 'high', got {kind!r}")
        self.a1 = (c - 1.0) / (c + 1.0)
        self.kind = kind
        self.sample_rate_hz = sample_rate_hz
        self._x = 0.0
        self._y = 0.0

    def reset(self, x: float) -> None:
        """Steady state of a constant input ``x``."""
        self._x = x
        self._y = x if self.kind == "low" else 0.0

    def __call__(self, x: float) -> float:
        y = self.b0 * x + self.b1 * self._x - self.a1 * self._y
        self._x = x
        self._y = y
        return y

    def frequency_response(self, frequency_hz) -> np.ndarray:
        """Complex gain at ``frequency_hz`` (array)."""
        z = np.exp(-2j * np.pi * np.asarray(frequency_hz, dtype=float) / self.sample_rate_hz)
        return (self.b0 + self.b1 * z) / (1.0 + self.a1 * z)


def oscillator_step(x: float, xd: float, h: float, w: float, zeta: float, b: float, c: float,
                    u0: float, u1: float) -> tuple[float, float]:
    """Advance ``x'' + 2 zeta w x' + (w^2 - c u) x = b u`` by ``h`` s, ``u`` going linearly from u0 to u1."""
    two_zw = 2.0 * zeta * w
    w2 = w * w
    um = 0.5 * (u0 + u1)
    hh = 0.5 * h
    a1 = b * u0 - two_zw * xd - (w2 - c * u0) * x
    x2, v2 = x + hh * xd, xd + hh * a1
    a2 = b * um - two_zw * v2 - (w2 - c * um) * x2
    x3, v3 = x + hh * v2, xd + hh * a2
    a3 = b * um - two_zw * v3 - (w2 - c * um) * x3
    x4, v4 = x + h * v3, xd + h * a3
    a4 = b * u1 - two_zw * v4 - (w2 - c * u1) * x4
    h6 = h / 6.0
    return x + h6 * (xd + 2.0 * v2 + 2.0 * v3 + v4), xd + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
