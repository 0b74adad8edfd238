"""The model's physics against analytic results, Floquet theory and the dissertation's observations."""

import math

import numpy as np
import pytest
from scipy.signal import find_peaks

from tail_common.acquisition import BridgeConfig
from tail_common.parameters import load_plant_parameters
from tail_excitation.programs import ExcitationProgram, PluckEvent, QuietStep, sine_program
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients, escape_limits_ue
from tail_model.rig import RigConfig
from tail_model.simulation import simulate
from tail_model.testing import floquet_threshold_g

PARAMS = load_plant_parameters()
QUIET = RigConfig(strain_gage=BridgeConfig(noise_rms_v=0.0), accelerometer_noise_rms_g=0.0)


def _free_decay(tail, clamp, pluck_ue, duration_s):
    cfg = RigConfig(clamped_tail=clamp, strain_gage=BridgeConfig(noise_rms_v=0.0), accelerometer_noise_rms_g=0.0)
    program = ExcitationProgram(steps=(QuietStep(0.0),), events=(PluckEvent(0.0, tail, pluck_ue),))
    result = simulate(PARAMS, cfg, program, duration_s)
    col = 0 if tail == "right" else 2
    return result.t_s, result.state[:, col]


@pytest.mark.parametrize("tail,clamp", [("right", "left"), ("left", "right")])
def test_free_decay_with_the_other_clamped_rings_at_the_clamped_frequency(tail, clamp):
    # Small amplitude: the cubic term shifts the frequency by 3 alpha a^2 / (8 w) -> negligible at 0.01 ue.
    t, u = _free_decay(tail, clamp, 0.01, 20.0)
    up = np.flatnonzero((u[:-1] < 0) & (u[1:] >= 0))
    crossings = t[up] - u[up] * (t[up + 1] - t[up]) / (u[up + 1] - u[up])
    measured_hz = (len(crossings) - 1) / (crossings[-1] - crossings[0])
    w = PARAMS.tail(tail).natural_frequency_rad_s
    expected_hz = math.sqrt(w * w + PARAMS.coupling_per_s2) / (2 * math.pi)
    assert measured_hz == pytest.approx(expected_hz, rel=1e-3)
    assert PARAMS.clamped_frequency_hz(tail) == pytest.approx(expected_hz, rel=1e-12)


@pytest.mark.parametrize("tail,clamp", [("right", "left"), ("left", "right")])
def test_small_free_decay_is_at_the_linear_damping(tail, clamp):
    # 1e-3 ue: quadratic damping adds 4 mu3 w a / (3 pi) ~ 1e-5 1/s, < 0.1 % of mu.
    t, u = _free_decay(tail, clamp, 1e-3, 60.0)
    peaks, _ = find_peaks(u)
    slope = np.polyfit(t[peaks], np.log(u[peaks]), 1)[0]
    assert -slope == pytest.approx(PARAMS.tail(tail).linear_damping_per_s, rel=0.02)


def _pluck_response(amplitude_g, duration_s, pluck_ue=1.0):
    program = sine_program(amplitude_g, 18.0, 0.0, plucks=(PluckEvent(0.0, "right", pluck_ue),))
    result = simulate(PARAMS, QUIET, program, duration_s)
    last = result.t_s > duration_s - 1.0
    return np.abs(result.state[last][:, [0, 2]]).max(axis=0)


def test_a_pluck_decays_below_the_floquet_threshold_and_grows_above():
    threshold = floquet_threshold_g(PARAMS, 18.0)
    assert 0.1 < threshold < 3.0
    below = _pluck_response(0.9 * threshold, 40.0)
    above = _pluck_response(1.1 * threshold, 20.0)
    # Below: Floquet exponent ~ -0.015 1/s -> about 0.55 of the pluck after 40 s. Above: +0.23 1/s.
    assert below.max() < 0.7
    assert above.max() > 10.0


def test_parametric_resonance_at_18hz_3g_settles_near_two_hundred_microstrain():
    amplitudes = _pluck_response(3.0, 30.0, pluck_ue=5.0)
    # Of order 10^2 ue on both tails (docs/model.md: about 150 and 460 ue).
    assert 100.0 < amplitudes[0] < 300.0
    assert 300.0 < amplitudes[1] < 700.0


def test_coexisting_responses_near_17hz_3_2g_include_the_trivial_one():
    c = ModelCoefficients.from_parameters(PARAMS)
    w = 2 * math.pi * 17.0
    # (u1, u2) released at rest: a small disturbance, then plucks of both tails with different ratios.
    u1 = np.array([0.5, 200.0, 60.0, -60.0])
    u2 = np.array([0.0, 100.0, 100.0, 400.0])
    zero = np.zeros_like(u1)
    # A 2 ms step (500 Hz, above the model's minimum integration rate) is ample to tell attractors apart.
    tr = integrate(c, (u1, zero, u2, zero), 0.0, 40.0, 0.002, lambda t: (3.2 * np.cos(w * t), 0.0, 0.0),
                   record_every=2, escape_limits_ue=escape_limits_ue(PARAMS, 1.25))
    assert not tr.escaped.any()
    last = tr.t_s > 38.0
    amp = np.abs(tr.state[last][:, [0, 2]]).max(axis=0)  # (2, n): right and left per trajectory
    in_phase = np.sum(tr.state[last][:, 0] * tr.state[last][:, 2], axis=0) > 0
    trivial = amp.max(axis=0) < 5.0
    assert trivial[0]
    responses = {(bool(t), round(float(a1), -1), round(float(a2), -1), bool(p))
                 for t, a1, a2, p in zip(trivial, amp[0], amp[1], in_phase)}
    nontrivial = {r for r in responses if not r[0]}
    # At least two distinct nontrivial responses beside the trivial one, differing in phase relation.
    assert len(nontrivial) >= 2
    assert {r[3] for r in nontrivial} == {True, False}
