"""Nonlinear identification of a clamped tail (tail_identification.force_response_fit): the round trip.

Free decay (W, mu, mq) then a downward amplitude sweep at 2.8 % below 2 W
(mu, mq, alpha, eta) on the simulated rig with noise, for the identified
parameters and for every parameter moved by 20 %.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tail_common.acquisition import BridgeConfig
from tail_common.errors import ConfigError
from tail_excitation.programs import AmplitudeSweepStep, ExcitationProgram
from tail_identification.force_response_fit import (
    PARAMETER_NAMES,
    FirstOrderCoefficients,
    ForceResponsePoint,
    ParametricHarmonicBalance,
    algebraic_solutions,
    fit_force_response,
    measurement_windows,
    sweep_points,
)
from tail_identification.modal import free_decay
from tail_identification.testing import CASES, DEFAULT, free_decay_record, run, run_sweep, true_theta
from tail_model.rig import RigConfig

RIG = RigConfig()
FULL_SCALE_UE = RIG.strain_gage.full_scale_v * RIG.strain_gage.ue_per_volt
THETA = true_theta(DEFAULT, "right")
W_RIGHT = 2 * math.pi * DEFAULT.clamped_frequency_hz("right")
OMEGA = 2 * math.pi * 18.0


def test_harmonic_balance_solution_is_a_periodic_orbit_of_the_ode():
    hb = ParametricHarmonicBalance()
    a = 115.0
    (p, q), _, x = hb.solve(a, W_RIGHT**2, OMEGA, THETA)
    force, gamma = math.hypot(p, q), math.atan2(q, p)
    mu, mq, alpha, eta = THETA
    # u = a cos(phi) + higher harmonics with phi = Omega t / 2 - gamma / 2, forcing F cos(Omega t).
    coef = np.r_[a, 0.0, x[2:]]
    k = np.arange(1, len(coef), 2)  # odd harmonics 1, 3, ...; coef holds (cos, sin) pairs
    phase = -gamma / 2
    u0 = float(np.sum(coef[0::2] * np.cos(k * phase) + coef[1::2] * np.sin(k * phase)))
    v0 = float(np.sum(k * OMEGA / 2 * (-coef[0::2] * np.sin(k * phase) + coef[1::2] * np.cos(k * phase))))

    def rhs(t, y):
        u, v = y
        return [v, -2 * mu * v - W_RIGHT**2 * u - alpha * u**3 - mq * v * abs(v)
                + eta * u * force * math.cos(OMEGA * t)]

    period = 2 * (2 * math.pi / OMEGA)
    end = solve_ivp(rhs, (0, period), [u0, v0], method="DOP853", rtol=1e-12, atol=1e-10).y[:, -1]
    assert end[0] == pytest.approx(u0, abs=1e-5 * a) and end[1] == pytest.approx(v0, abs=1e-5 * a * OMEGA)


def test_harmonic_balance_sensitivities_match_finite_differences():
    hb = ParametricHarmonicBalance()
    pq, sensitivity, _ = hb.solve(110.0, W_RIGHT**2, OMEGA, THETA)
    for j in range(5):
        step = 1e-6 * (THETA[j] if j < 4 else W_RIGHT**2)
        theta, stiffness = THETA.copy(), W_RIGHT**2
        if j < 4:
            theta[j] += step
        else:
            stiffness += step
        moved, _, _ = hb.solve(110.0, stiffness, OMEGA, theta)
        assert np.allclose((moved - pq) / step, sensitivity[:, j], rtol=1e-4, atol=1e-9 * abs(pq).max() / abs(step))


def test_amplitude_only_eq_2_35_has_two_admissible_solutions_and_the_linear_damping_picks_the_true_one():
    first = FirstOrderCoefficients.from_parameters(THETA, W_RIGHT, OMEGA)
    a = np.linspace(90.0, 130.0, 10)
    f_hz = W_RIGHT / (2 * math.pi)
    _, solutions = algebraic_solutions(first.force_g(a), a, f_hz, 18.0)
    admissible = [s for s in solutions if not s.reason]
    assert len(admissible) == 2 and len(solutions) == 8
    params = [s.coefficients.parameters(W_RIGHT, OMEGA) for s in admissible]
    assert np.allclose(params[0], THETA, rtol=1e-8)  # default rule: the smallest mu
    assert params[1][0] > 10 * THETA[0]  # the other trades quadratic for linear damping
    for hint in (0.5 * THETA[0], 2 * THETA[0]):
        _, hinted = algebraic_solutions(first.force_g(a), a, f_hz, 18.0, linear_damping_hint_per_s=hint)
        assert np.allclose(hinted[0].coefficients.parameters(W_RIGHT, OMEGA), THETA, rtol=1e-8)
    assert all("Phi > 0" in s.reason or "Psi < 0" in s.reason or "Lambda" in s.reason for s in solutions[2:])


@pytest.fixture(scope="module", params=[(c, t) for c in CASES for t in ("right", "left")], ids=lambda p: "-".join(p))
def round_trip(request):
    case, tail = request.param
    params = CASES[case]
    decay_record = free_decay_record(params, tail, 10.0, 60.0)
    decay = free_decay(decay_record.t_s[20:], decay_record.strain(tail)[20:], params.clamped_frequency_hz(tail),
                       full_scale=FULL_SCALE_UE)
    program, sweep = run_sweep(params, tail)
    assert sweep.fault is None
    points = sweep_points(sweep.t_s, sweep.strain(tail), sweep.base_accel_g, measurement_windows(program.segments()),
                          full_scale_ue=FULL_SCALE_UE, acquisition_filter=RIG.acquisition_filter)
    fit = fit_force_response(points, decay.natural_frequency_hz.value,
                             natural_frequency_std_hz=decay.natural_frequency_hz.std)
    return params, tail, decay, fit, points


def test_free_decay_recovers_the_clamped_frequency_and_both_dampings(round_trip):
    params, tail, decay, _, _ = round_trip
    W_hz = params.clamped_frequency_hz(tail)
    mu, mq = true_theta(params, tail)[:2]
    assert abs(decay.natural_frequency_hz.value / W_hz - 1) < 1e-3 and decay.natural_frequency_hz.contains(W_hz)
    assert abs(decay.linear_damping_per_s.value / mu - 1) < 0.1 and decay.linear_damping_per_s.contains(mu)
    assert abs(decay.quadratic_damping_per_ue.value / mq - 1) < 0.1 and decay.quadratic_damping_per_ue.contains(mq)
    assert decay.cubic_stiffness_per_s2_ue2.contains(true_theta(params, tail)[2])


def test_sweep_fit_recovers_the_nonlinear_parameters_inside_their_intervals(round_trip):
    params, tail, _, fit, points = round_trip
    assert fit.used_phase and not fit.constraints_active and not fit.excluded and len(fit.points) == len(points)
    for name, true in zip(PARAMETER_NAMES, true_theta(params, tail)):
        estimate = fit.estimates[name]
        assert estimate.contains(true), (name, estimate, true)
        if name != "linear_damping_per_s":  # mu has a short lever arm in the sweep: the free decay gives it
            assert abs(estimate.value / true - 1) < 0.1, (name, estimate, true)
    assert fit.residuals_g.shape == (len(points), 2) and np.sqrt(np.mean(fit.residuals_g**2)) < 1e-3


def test_amplitudes_alone_determine_the_parameters_hundreds_of_times_worse(round_trip):
    # The dissertation's route (eq 2.36) on the same points: over the branch's narrow amplitude range the four
    # terms of eq 2.35 are nearly collinear; either no algebraic solution is admissible (refused), or the
    # intervals are at least 100 x those of the fit with the phase.
    _, _, decay, with_phase, points = round_trip
    try:
        amplitudes = fit_force_response(points, decay.natural_frequency_hz.value,
                                        natural_frequency_std_hz=decay.natural_frequency_hz.std, use_phase=False)
    except ConfigError as err:
        assert "amplitudes alone do not determine the parameters" in str(err)
        return
    assert not amplitudes.used_phase
    for name in PARAMETER_NAMES:
        wide, narrow = amplitudes.estimates[name], with_phase.estimates[name]
        assert wide.high - wide.low > 100 * (narrow.high - narrow.low), name


def _sweep(amplitudes_g, **rig):
    step = AmplitudeSweepStep(frequency_hz=18.0, start_g=amplitudes_g[0], stop_g=amplitudes_g[1], step_g=0.25,
                              settle_s=3.0, measure_s=1.5, direction="up")
    program = ExcitationProgram(output="shaker", steps=(step,))
    result = run(DEFAULT, program, clamped="left", **rig)
    return program, result


def test_a_sweep_without_nontrivial_response_is_refused():
    program, result = _sweep((0.5, 1.5))  # from rest, below the 2.3 g threshold: the trivial branch
    points = sweep_points(result.t_s, result.strain("right"), result.base_accel_g,
                          measurement_windows(program.segments()))
    with pytest.raises(ConfigError, match="the sweep has no nontrivial response"):
        fit_force_response(points, DEFAULT.clamped_frequency_hz("right"))


def test_clipped_and_too_short_sweeps_are_refused():
    # A 0.3 V (57 ue) conditioner range under a 107 ue response at 2 g.
    program, result = _sweep((2.0, 2.0), initial_strain_ue=(110.0, 0.0), strain_gage=BridgeConfig(full_scale_v=0.3))
    windows = measurement_windows(program.segments())
    with pytest.raises(ConfigError, match="sweep step at 2 g.*strain is clipped"):
        sweep_points(result.t_s, result.strain("right"), result.base_accel_g, windows,
                     full_scale_ue=0.3 * BridgeConfig().ue_per_volt)
    with pytest.raises(ConfigError, match="10 periods at 9 Hz .* are needed"):
        sweep_points(result.t_s[:-2000], result.strain("right")[:-2000], result.base_accel_g[:-2000], windows)


def test_too_few_points_and_hardening_data_are_refused():
    hb = ParametricHarmonicBalance()
    hardening = THETA * np.array([1, 1, -1, 1])
    points = []
    for a in np.linspace(40.0, 80.0, 6):
        (p, q), _, _ = hb.solve(a, W_RIGHT**2, 2 * math.pi * 19.0, hardening)
        points.append(ForceResponsePoint(19.0, math.hypot(p, q), a, math.atan2(q, p), 1e-3, 0.0))
    with pytest.raises(ConfigError, match="violates the sign constraints"):
        fit_force_response(points, W_RIGHT / (2 * math.pi))
    with pytest.raises(ConfigError, match="3 usable nontrivial steady states.*at least 4"):
        fit_force_response(points[:3], W_RIGHT / (2 * math.pi))
