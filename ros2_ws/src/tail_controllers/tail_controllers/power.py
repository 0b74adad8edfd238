"""Actuator power, P = V I with I = C dV/dt (eqs 5.36-5.39, 7.44-7.48), per sample and over a window.

The PZT patch is a capacitor C. Between two samples the drive goes from
V_k-1 to V_k, so the discrete instantaneous power is taken as::

    P_k = C (V_k + V_k-1)/2 (V_k - V_k-1)/(t_k - t_k-1) = C (V_k^2 - V_k-1^2) / (2 (t_k - t_k-1))

-- V C dV/dt at the middle of the interval, and exactly the rate of change of
the energy C V^2 / 2 stored in the patch. A capacitor's power is reactive:
over whole periods its plain mean is ~0 (eq 5.39 has no constant term), so
the meter reports, over ``window_s``, the mean of |P| (the power the
amplifier must source and sink) and the peak |P|, besides the instantaneous
value.
"""

from __future__ import annotations

import collections

import numpy as np

__all__ = ["PowerMeter", "instantaneous_power_w"]


def instantaneous_power_w(t_s: np.ndarray, voltage_v: np.ndarray, capacitance_f: float) -> np.ndarray:
    """P_k (W) of a sampled drive voltage (module docstring); P_0 = 0 (the drive starts from 0 V)."""
    t_s = np.asarray(t_s, dtype=float)
    v = np.asarray(voltage_v, dtype=float)
    if t_s.shape != v.shape or t_s.ndim != 1 or len(t_s) < 2:
        raise ValueError("instantaneous_power_w needs matching 1-D t_s and voltage_v with at least 2 samples")
    previous = np.concatenate([[0.0], v[:-1]])
    dt = np.diff(t_s, prepend=2.0 * t_s[0] - t_s[1])
    return capacitance_f * (v * v - previous * previous) / (2.0 * dt)


class PowerMeter:
    """Instantaneous power and its windowed mean |P| and peak |P|, one sample at a time."""

    def __init__(self, capacitance_f: float, window_s: float, sample_period_s: float):
        self.capacitance_f = capacitance_f
        self._n = max(1, int(round(window_s / sample_period_s)))
        self._window: collections.deque[float] = collections.deque()
        self._peaks: collections.deque[tuple[int, float]] = collections.deque()  # decreasing |P|
        self._sum = 0.0
        self._k = 0
        self._voltage_v = 0.0
        self.power_w = 0.0

    def update(self, voltage_v: float, interval_s: float) -> float:
        """Take the command of this sample, held since ``interval_s`` after the previous one; returns P (W)."""
        p = self.capacitance_f * (voltage_v * voltage_v - self._voltage_v * self._voltage_v) / (2.0 * interval_s)
        self._voltage_v = voltage_v
        self.power_w = p
        a = abs(p)
        self._window.append(a)
        self._sum += a
        if len(self._window) > self._n:
            self._sum -= self._window.popleft()
        while self._peaks and self._peaks[-1][1] <= a:
            self._peaks.pop()
        self._peaks.append((self._k, a))
        while self._peaks[0][0] <= self._k - self._n:
            self._peaks.popleft()
        self._k += 1
        return p

    @property
    def mean_abs_power_w(self) -> float:
        """Mean |P| over the window (W)."""
        return self._sum / len(self._window) if self._window else 0.0

    @property
    def peak_power_w(self) -> float:
        """Peak |P| over the window (W)."""
        return self._peaks[0][1] if self._peaks else 0.0
