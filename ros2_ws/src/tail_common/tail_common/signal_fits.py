"""Steady-state response of a sampled signal: amplitude and phase at a known frequency.

Every function takes ``(t_s, signal, ...)`` in that order (as scipy.signal
takes its signal first). Amplitudes come from a least-squares fit of
``A cos(2 pi f t + phi) + offset`` over a window -- the lock-in estimate,
exact for a pure tone and unbiased by leakage when the window is long --
rather than from an FFT peak, which the dissertation read off its analyzer.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["HarmonicFit", "harmonic_fit", "FourierFit", "fourier_fit", "dominant_frequency_hz",
           "phase_difference_rad", "phase_relation", "SteadyState", "steady_state"]


@dataclasses.dataclass(frozen=True)
class HarmonicFit:
    """``signal ~ amplitude cos(2 pi frequency_hz t + phase_rad) + offset`` over the fitted window."""

    frequency_hz: float
    amplitude: float
    phase_rad: float
    offset: float
    residual_rms: float


def harmonic_fit(t_s: np.ndarray, signal: np.ndarray, frequency_hz: float) -> HarmonicFit:
    """Least-squares amplitude and phase of ``signal`` at ``frequency_hz``."""
    t_s = np.asarray(t_s, dtype=float)
    signal = np.asarray(signal, dtype=float)
    if t_s.shape != signal.shape or t_s.ndim != 1 or len(t_s) < 4:
        raise ValueError("harmonic_fit needs matching 1-D t_s and signal with at least 4 samples")
    w = 2.0 * math.pi * frequency_hz
    basis = np.column_stack([np.cos(w * t_s), np.sin(w * t_s), np.ones_like(t_s)])
    (c, s, offset), *_ = np.linalg.lstsq(basis, signal, rcond=None)
    residual = signal - basis @ np.array([c, s, offset])
    # c cos + s sin = A cos(wt + phi) with A cos(phi) = c, -A sin(phi) = s.
    return HarmonicFit(frequency_hz, float(math.hypot(c, s)), float(math.atan2(-s, c)), float(offset),
                       float(np.sqrt(np.mean(residual**2))))


@dataclasses.dataclass(frozen=True)
class FourierFit:
    """``signal ~ offset + Re(sum_k coefficients[k-1] exp(i k 2 pi frequency_hz t))`` over the fitted window.

    ``coefficients`` are complex (one per harmonic k = 1 .. n; ``|c_k|`` the amplitude,
    ``arg c_k`` the phase at t = 0 of the time axis given). ``standard_errors[k-1]`` is the
    standard error of harmonic k's real and imaginary parts, estimated from the residual
    near that frequency (coloured noise -- a velocity observer's, a closed loop's -- is not
    white, and a single residual variance would misstate it at some harmonics).
    """

    frequency_hz: float
    coefficients: np.ndarray
    offset: float
    residual_rms: float
    standard_errors: np.ndarray

    def amplitude(self, k: int = 1) -> float:
        """Amplitude of harmonic ``k``."""
        return float(abs(self.coefficients[k - 1]))

    @property
    def standard_error(self) -> float:
        """The largest of :attr:`standard_errors`."""
        return float(np.max(self.standard_errors))


#: Neighbouring frequencies (in units of 1 / window length, both sides) whose residual spectrum gives a harmonic's
#: noise; the nearest one is left out (the fit's own leakage is largest there).
_NOISE_BINS = (2, 3, 4, 5, 6)


def fourier_fit(t_s: np.ndarray, signal: np.ndarray, frequency_hz: float, harmonics: int = 1) -> FourierFit:
    """Least-squares Fourier coefficients of ``signal`` at ``frequency_hz`` and its harmonics 2 .. ``harmonics``.

    The multi-harmonic form of :func:`harmonic_fit` (which it equals for ``harmonics = 1``:
    ``coefficients[0] = amplitude exp(i phase_rad)``): a periodic response's Fourier series,
    estimated from a window that need not hold whole periods. The standard error of
    harmonic k is the rms of the residual's coefficient ``(2/N) sum r exp(-i 2 pi f t)`` at
    the frequencies ``k f +- j / T`` (j = 2 .. 6, T the window): what the same estimator
    returns on the noise alone next to that harmonic.
    """
    t_s = np.asarray(t_s, dtype=float)
    signal = np.asarray(signal, dtype=float)
    if harmonics < 1:
        raise ValueError("fourier_fit needs harmonics >= 1")
    if t_s.shape != signal.shape or t_s.ndim != 1 or len(t_s) < 2 * harmonics + 2:
        raise ValueError(f"fourier_fit needs matching 1-D t_s and signal with at least {2 * harmonics + 2} samples")
    phase = 2.0 * math.pi * frequency_hz * t_s
    columns = []
    for k in range(1, harmonics + 1):
        columns += [np.cos(k * phase), np.sin(k * phase)]
    basis = np.column_stack(columns + [np.ones_like(t_s)])
    solution, *_ = np.linalg.lstsq(basis, signal, rcond=None)
    residual = signal - basis @ solution
    # a cos + b sin = Re((a - i b) exp(i w t))
    coefficients = solution[0:-1:2] - 1j * solution[1:-1:2]
    span = float(t_s[-1] - t_s[0]) * len(t_s) / max(len(t_s) - 1, 1)
    offsets = np.array([j / span for j in _NOISE_BINS] + [-j / span for j in _NOISE_BINS])
    probes = (np.arange(1, harmonics + 1)[:, None] * frequency_hz + offsets[None, :])
    noise = np.exp(-2j * math.pi * probes[:, :, None] * t_s[None, None, :]) @ residual * (2.0 / len(t_s))
    standard_errors = np.sqrt(np.mean(np.abs(noise) ** 2, axis=1) / 2.0)
    return FourierFit(frequency_hz, coefficients, float(solution[-1]), float(np.sqrt(np.mean(residual ** 2))),
                      standard_errors)


def dominant_frequency_hz(t_s: np.ndarray, signal: np.ndarray) -> float:
    """Frequency of the largest spectral peak (Hann window, parabolic interpolation)."""
    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(signal, dtype=float) - np.mean(signal)
    dt = float(np.median(np.diff(t_s)))
    spectrum = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    i = int(np.argmax(spectrum[1:]) + 1)
    if 1 <= i < len(spectrum) - 1:
        a, b, c = np.log(spectrum[i - 1: i + 2] + 1e-300)
        i = i + 0.5 * (a - c) / (a - 2 * b + c)
    return float(i / (len(x) * dt))


def phase_difference_rad(first: HarmonicFit, second: HarmonicFit) -> float:
    """Phase of ``second`` relative to ``first``, wrapped to (-pi, pi]."""
    d = second.phase_rad - first.phase_rad
    return float(math.atan2(math.sin(d), math.cos(d)))


def phase_relation(phase_difference: float) -> str:
    """``'in phase'`` if the tails' phase difference is within 90 degrees, else ``'out of phase'``."""
    return "in phase" if abs(phase_difference) < 0.5 * math.pi else "out of phase"


@dataclasses.dataclass(frozen=True)
class SteadyState:
    """Result of :func:`steady_state`: whether the amplitude has settled, and the last window's fit."""

    settled: bool
    fit: HarmonicFit
    window_amplitudes: tuple[float, ...]


def steady_state(t_s: np.ndarray, signal: np.ndarray, frequency_hz: float, *, window_s: float = 2.0,
                 windows: int = 3, tolerance: float = 0.01, floor: float = 0.0) -> SteadyState:
    """Has the response settled? Compare the fitted amplitude over the last ``windows`` windows.

    Settled when every window's amplitude is within ``tolerance`` (relative)
    of the last one, or all are below ``floor`` (the trivial response).
    """
    t_s = np.asarray(t_s, dtype=float)
    signal = np.asarray(signal, dtype=float)
    end = t_s[-1]
    amplitudes = []
    fit = None
    for j in range(windows, 0, -1):
        lo, hi = end - j * window_s, end - (j - 1) * window_s
        m = (t_s > lo) & (t_s <= hi)
        if m.sum() < 4 or lo < t_s[0]:
            return SteadyState(False, harmonic_fit(t_s[-8:], signal[-8:], frequency_hz), ())
        fit = harmonic_fit(t_s[m], signal[m], frequency_hz)
        amplitudes.append(fit.amplitude)
    last = amplitudes[-1]
    settled = all(a < floor for a in amplitudes) or all(abs(a - last) <= tolerance * last for a in amplitudes)
    return SteadyState(bool(settled), fit, tuple(amplitudes))
