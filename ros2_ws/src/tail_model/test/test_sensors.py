"""The measurement chain: eq 7.40 both ways, the acquisition low-pass, seeded noise, clipping."""

import math

import numpy as np
import pytest
from scipy import signal

from tail_common.acquisition import (
    BridgeConfig,
    LowPassConfig,
    LowPassFilter,
    bridge_voltage_to_strain,
    strain_to_bridge_voltage,
)
from tail_model.sensors import GaussianNoise, StrainGageChannel

BRIDGE = BridgeConfig()


def test_eq_7_40_reproduces_the_dissertations_conversion():
    # "0.33 V = 62 ue" (ch. 5.5.3) with V_exc = 10 V, G = 1000, GF = 2.12.
    assert bridge_voltage_to_strain(0.33, BRIDGE) == pytest.approx(4 * 0.33 / (10 * 1000 * 2.12) * 1e6)
    assert round(bridge_voltage_to_strain(0.33, BRIDGE)) == 62


def test_bridge_conversion_round_trips():
    strain = np.array([-1500.0, -62.3, 0.0, 1e-3, 470.0])
    np.testing.assert_allclose(bridge_voltage_to_strain(strain_to_bridge_voltage(strain, BRIDGE), BRIDGE), strain,
                               rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("order", [1, 2, 4])
def test_lowpass_per_sample_matches_scipy_and_has_minus_3db_at_cutoff(order):
    fs = 2000.0
    lp = LowPassFilter(LowPassConfig(100.0, order), fs)
    x = np.random.default_rng(1).standard_normal(4000)
    ours = np.array([lp(v) for v in x])
    sos = signal.butter(order, 100.0, fs=fs, output="sos")
    np.testing.assert_allclose(ours, signal.sosfilt(sos, x), rtol=1e-9, atol=1e-12)
    assert abs(lp.frequency_response(100.0)[0]) == pytest.approx(1 / math.sqrt(2), rel=1e-6)


def test_lowpass_phase_lag_at_the_tail_frequency_is_reported():
    lp = LowPassFilter(LowPassConfig(100.0, 2), 2000.0)
    lag_deg = -math.degrees(np.angle(lp.frequency_response(9.135)[0]))
    # Analog 2nd-order Butterworth: atan(sqrt(2) r / (1 - r^2)), r = f/fc ~ 7.4 deg; bilinear is close.
    r = 9.135 / 100.0
    assert lag_deg == pytest.approx(math.degrees(math.atan2(math.sqrt(2) * r, 1 - r * r)), rel=0.02)


def test_lowpass_reset_settles_on_a_constant():
    lp = LowPassFilter(LowPassConfig(100.0, 4), 2000.0)
    lp.reset(3.5)
    assert all(lp(3.5) == pytest.approx(3.5, rel=1e-12) for _ in range(50))


def test_noise_is_seeded_and_has_its_rms():
    a = GaussianNoise(0.25, np.random.default_rng(7))
    b = GaussianNoise(0.25, np.random.default_rng(7))
    xa = np.array([a() for _ in range(20000)])
    xb = np.array([b() for _ in range(20000)])
    assert np.array_equal(xa, xb)
    assert np.std(xa) == pytest.approx(0.25, rel=0.03)


def test_strain_channel_clips_at_full_scale_and_counts_it():
    ch = StrainGageChannel(BridgeConfig(noise_rms_v=0.0, full_scale_v=1.0), LowPassConfig(order=0), 2000.0,
                           np.random.default_rng(0))
    full_scale_ue = bridge_voltage_to_strain(1.0, BRIDGE)
    assert ch(5000.0) == pytest.approx(full_scale_ue)
    assert ch(-5000.0) == pytest.approx(-full_scale_ue)
    assert ch(100.0) == pytest.approx(100.0)
    assert ch.clipped_samples == 2


def test_strain_channel_noise_is_in_bridge_volts():
    ch = StrainGageChannel(BridgeConfig(noise_rms_v=1e-3), LowPassConfig(order=0), 2000.0, np.random.default_rng(3))
    x = np.array([ch(0.0) for _ in range(20000)])
    assert np.std(x) == pytest.approx(bridge_voltage_to_strain(1e-3, BRIDGE), rel=0.03)
