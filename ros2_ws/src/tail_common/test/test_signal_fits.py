"""tail_common.signal_fits.fourier_fit: the multi-harmonic least-squares fit and its standard errors."""

import math

import numpy as np
import pytest

from tail_common.signal_fits import fourier_fit, harmonic_fit


def test_fourier_fit_recovers_harmonics_from_a_window_of_no_whole_periods():
    rng = np.random.default_rng(3)
    t = np.arange(2137) * 0.0005 + 0.31
    w = 2 * math.pi * 8.8
    c = np.array([40 - 25j, 0.0, 2 + 0.5j])
    clean = 1.5 + sum((ck * np.exp(1j * (k + 1) * w * t)).real for k, ck in enumerate(c))
    fit = fourier_fit(t, clean, 8.8, 3)
    assert np.allclose(fit.coefficients, c, atol=1e-9) and fit.offset == pytest.approx(1.5)
    one = harmonic_fit(t, clean - (c[2] * np.exp(3j * w * t)).real, 8.8)
    first = fourier_fit(t, clean - (c[2] * np.exp(3j * w * t)).real, 8.8, 1)
    assert first.coefficients[0] == pytest.approx(one.amplitude * np.exp(1j * one.phase_rad))
    # the standard error is what the scatter of the estimate over noise draws is
    sigma = 0.5
    draws = np.array([fourier_fit(t, clean + rng.normal(0, sigma, t.size), 8.8, 3).coefficients for _ in range(80)])
    scatter = np.sqrt(np.mean(np.abs(draws - c) ** 2, axis=0) / 2.0)
    predicted = fourier_fit(t, clean + rng.normal(0, sigma, t.size), 8.8, 3).standard_errors
    assert np.allclose(predicted, scatter, rtol=0.35)
    assert np.allclose(scatter, sigma * math.sqrt(2.0 / t.size), rtol=0.25)  # white noise: sigma sqrt(2/N)
    with pytest.raises(ValueError, match="harmonics"):
        fourier_fit(t, clean, 8.8, 0)
