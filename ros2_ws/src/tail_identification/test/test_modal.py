"""Modal parameters (tail_identification.modal): analytic FRFs, simulated hammer tests and free decays."""

import math

import numpy as np
import pytest

from tail_common.acquisition import BridgeConfig
from tail_common.errors import ConfigError
from tail_identification.modal import (
    free_decay,
    half_power,
    identify_impact_modes,
    modal_stiffness,
    rational_fraction_fit,
)
from tail_identification.testing import CASES, DEFAULT, free_decay_record, hammer_program, linear, run

DECAY = 0.92  # 1/s, an exponential window falling to 1e-4 over 10 s


def _two_tail_receptance(params, frequency_hz, window_decay):
    """Column 1 (force on the right tail) of (s^2 I + C s + K)^-1 at s + window_decay, and K."""
    w1, w2 = (2 * math.pi * params.tail(t).natural_frequency_hz for t in ("right", "left"))
    k = params.coupling_per_s2
    stiffness = np.array([[w1 * w1 + k, -k], [-k, w2 * w2 + k]])
    damping = np.diag([2 * params.right.linear_damping_per_s, 2 * params.left.linear_damping_per_s])
    s = 2j * math.pi * np.asarray(frequency_hz) + window_decay
    return np.array([np.linalg.inv(x * x * np.eye(2) + x * damping + stiffness)[:, 0] for x in s]), stiffness


def test_half_power_points_give_the_exact_frequency_and_damping_of_a_windowed_receptance():
    W, mu = 2 * math.pi * 9.2548, 0.01357
    f = np.arange(8.0, 10.5, 0.0125)
    s = 2j * math.pi * f + DECAY
    result = half_power(f, 1.0 / (s * s + 2 * mu * s + W * W), window_decay_per_s=DECAY)
    assert result.natural_frequency_hz == pytest.approx(W / (2 * math.pi), rel=1e-9)
    assert result.decay_rate_per_s == pytest.approx(mu, rel=1e-6)
    assert result.damping_ratio == pytest.approx(mu / W, rel=1e-6)
    f1, f2 = result.half_power_hz
    assert f1 < result.peak_hz < f2 and (f2 - f1) == pytest.approx(2 * (mu + DECAY) / (2 * math.pi), rel=1e-3)
    with pytest.raises(ConfigError, match="no half-power point inside the band"):
        half_power(f[(f > 9.2) & (f < 9.3)], 1.0 / (s * s + 2 * mu * s + W * W)[(f > 9.2) & (f < 9.3)])


@pytest.mark.parametrize("case", ["default", "perturbed"])
def test_rational_fraction_fit_gives_the_coupled_modes_and_the_stiffness_matrix(case):
    params = CASES[case]
    f = np.arange(6.0, 12.5, 0.0125)
    h, stiffness = _two_tail_receptance(params, f, DECAY)
    fit = rational_fraction_fit(f, h, 2, window_decay_per_s=DECAY)
    damping = np.diag([2 * params.right.linear_damping_per_s, 2 * params.left.linear_damping_per_s])
    state = np.block([[np.zeros((2, 2)), np.eye(2)], [-stiffness, -damping]])
    poles = np.sort_complex([p for p in np.linalg.eigvals(state) if p.imag > 0])
    assert np.allclose(fit.poles_rad_s, poles, rtol=0, atol=1e-5)
    # Real modes drop the non-proportional damping's imaginary parts: an O(damping ratio) approximation,
    # below the 0.1 % asked of the natural frequencies.
    ms = modal_stiffness(fit)
    assert ms.orthogonality_error < 1e-3
    for i, tail in enumerate(("right", "left")):
        assert ms.natural_frequency_hz(i) == pytest.approx(params.tail(tail).natural_frequency_hz, rel=1e-3)
    assert ms.coupling_per_s2 == pytest.approx(params.coupling_per_s2, rel=1e-2)
    with pytest.raises(ConfigError, match="fewer than n_modes"):
        rational_fraction_fit(f[f < 8.0], h[f < 8.0], 2, window_decay_per_s=DECAY)


def _clamped_hammer(params):
    result = run(params, hammer_program("right", 45600.0, count=4), clamped="left")
    modes = identify_impact_modes(result.t_s, result.excitation_force_ue_per_s2[:, 0], result.strain("right"),
                                  n_modes=1, band_hz=(8.0, 10.5), record_s=10.0, window_end_fraction=1e-4)
    return result, modes


def test_impact_test_of_a_linear_clamped_tail_recovers_frequency_damping_and_unit_modal_mass():
    params = linear(DEFAULT, "right")
    _, modes = _clamped_hammer(params)
    W_hz = params.clamped_frequency_hz("right")
    mu = params.right.linear_damping_per_s
    frequency, decay = modes.natural_frequency_hz[0], modes.decay_rate_per_s[0]
    assert abs(frequency.value / W_hz - 1) < 1e-3 and frequency.contains(W_hz)
    assert abs(decay.value / mu - 1) < 0.1 and decay.contains(mu)
    zeta = modes.half_power_damping_ratio
    assert abs(zeta.value / (mu / (2 * math.pi * W_hz)) - 1) < 0.1 and zeta.contains(mu / (2 * math.pi * W_hz))
    assert modes.half_power_natural_frequency_hz.contains(W_hz)
    # The ODE is mass normalised: the modal constant 2 i w_d r of a clamped tail is 1.
    assert modes.fit.modal_constants[0, 0] == pytest.approx(1.0, abs=0.01)


def test_impact_test_of_the_nonlinear_tail_measures_the_equivalent_damping_at_its_amplitude():
    # The identified tail: quadratic damping makes the hammer's decay rate mu + 4 mq W a / (3 pi) at the
    # amplitude a of the test, far above mu; the frequency stays within 0.1 % (cubic shift 1e-4 at 5 ue).
    # Over a 10 s record the amplitude falls from its peak to about 0.6 of it.
    result, modes = _clamped_hammer(DEFAULT)
    W_hz = DEFAULT.clamped_frequency_hz("right")
    assert abs(modes.natural_frequency_hz[0].value / W_hz - 1) < 1e-3
    tail = DEFAULT.right
    equivalent_per_ue = 4 * tail.quadratic_damping_per_ue * 2 * math.pi * W_hz / (3 * math.pi)
    peak_ue = np.max(np.abs(result.strain("right")))
    decay = modes.decay_rate_per_s[0].value
    assert tail.linear_damping_per_s + 0.5 * equivalent_per_ue * peak_ue < decay
    assert decay < tail.linear_damping_per_s + equivalent_per_ue * peak_ue


@pytest.mark.parametrize("case", ["default", "perturbed"])
def test_free_tails_hammer_test_gives_both_coupled_modes_and_the_coupling_k(case):
    params = CASES[case]
    result = run(params, hammer_program("right", 45600.0, count=4, stop_tails=("right", "left")))
    _, stiffness = _two_tail_receptance(params, [9.0], 0.0)
    expected_hz = np.sqrt(np.linalg.eigvalsh(stiffness)) / (2 * math.pi)
    band = (expected_hz[0] - 1.2, expected_hz[1] + 1.2)
    modes = identify_impact_modes(result.t_s, result.excitation_force_ue_per_s2[:, 0], result.strain_ue,
                                  n_modes=2, band_hz=band, record_s=10.0, window_end_fraction=1e-4)
    for estimate, expected in zip(modes.natural_frequency_hz, expected_hz):
        assert abs(estimate.value / expected - 1) < 1e-3
    # The mode shapes come from the residues, which the transfer channel's noise moves by about 0.5 % with
    # 4 hits of 5 ue: enough for k within the 15 % asked of it, not for w_i within 0.1 % (see the README).
    assert abs(modal_stiffness(modes.fit).coupling_per_s2 / params.coupling_per_s2 - 1) < 0.15


def test_log_decrement_of_a_linear_tail_is_its_decay_over_the_frequency():
    params = linear(DEFAULT, "right")
    record = free_decay_record(params, "right", 10.0, 30.0)
    decay = free_decay(record.t_s[20:], record.strain("right")[20:], 9.25)
    W_hz = params.clamped_frequency_hz("right")
    mu = params.right.linear_damping_per_s
    delta = decay.log_decrements
    assert abs(np.mean(delta) - mu / W_hz) < 4 * np.std(delta) / math.sqrt(len(delta))
    assert decay.linear_damping_per_s.contains(mu) and decay.quadratic_damping_per_ue.contains(0.0)
    assert decay.natural_frequency_hz.contains(W_hz)


def test_free_decay_refuses_short_noisy_and_clipped_records():
    record = free_decay_record(DEFAULT, "right", 10.0, 30.0)
    t, u = record.t_s[20:], record.strain("right")[20:]
    with pytest.raises(ConfigError, match="free decay is too short: .* at least 6 are needed"):
        free_decay(t[:8000], u[:8000], 9.25)
    quiet = free_decay_record(DEFAULT, "right", 0.0, 30.0)
    with pytest.raises(ConfigError, match="windows with a response above the noise"):
        free_decay(quiet.t_s, quiet.strain("right"), 9.25)
    clipped = run(DEFAULT, hammer_program("right", 45600.0, count=1, tail_s=8.0), clamped="left",
                  strain_gage=BridgeConfig(full_scale_v=0.02))
    with pytest.raises(ConfigError, match="free decay is clipped"):
        free_decay(clipped.t_s, clipped.strain("right"), 9.25, full_scale=0.02 * BridgeConfig().ue_per_volt)
