"""The coupling k from a coupled amplitude sweep (tail_identification.coupling_fit): the round trip.

Both tails free, a downward amplitude sweep at 18 Hz (the dissertation's ch. 2.5 experiment; 21.5 Hz for the
perturbed tails) on the simulated rig with noise, the clamped-tail models given exactly; then k by the full-ODE
fit, against the truth, for the identified parameters and for every parameter moved by 20 %.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tail_common.errors import ConfigError
from tail_identification.coupling_fit import (
    ClampedTailModel,
    CoupledHarmonicBalance,
    CoupledPoint,
    coupled_sweep_points,
    fit_coupling,
)
from tail_identification.force_response_fit import measurement_windows
from tail_identification.testing import CASES, DEFAULT, plan_run


def _models(params):
    return ClampedTailModel.from_parameters(params, "right"), ClampedTailModel.from_parameters(params, "left")


def _theta(params):
    return np.array([m.values for m in _models(params)])


@pytest.fixture(scope="module", params=list(CASES), ids=list(CASES))
def coupled_round_trip(request):
    params = CASES[request.param]
    run = plan_run(request.param, "coupled")
    points = coupled_sweep_points(run.t_s, run.strain_ue, run.base_accel_g, measurement_windows(run.segments),
                                  acquisition_filter=run.rig.acquisition_filter)
    return params, points, fit_coupling(points, *_models(params))


def test_coupled_harmonic_balance_solution_is_a_periodic_orbit_of_the_ode():
    hb = CoupledHarmonicBalance()
    theta, k, force, omega = _theta(DEFAULT), DEFAULT.coupling_per_s2, 3.0, 2 * math.pi * 18.0
    # Start from a measured-like state: right ~150 ue, left ~470 ue (both nontrivial, coupled branch).
    x, _ = hb.solve(force, omega, theta, k, hb.start_vector(np.array([150.0, 0.0, 0.0, 470.0])))
    n = hb.n
    harmonic = np.arange(1, n // 2 + 1) * 2 - 1  # odd harmonics; x holds (cos, sin) pairs per tail
    w = 0.5 * omega

    def state(c):  # u, u' at phi = 0 (t = 0 with tau = 0)
        return float(np.sum(c[0::2])), float(np.sum(harmonic * w * c[1::2]))

    u1, v1 = state(x[:n])
    u2, v2 = state(x[n:])
    assert min(abs(u1) + abs(v1) / w, abs(u2) + abs(v2) / w) > 50.0  # a nontrivial orbit

    def rhs(t, y):
        out = []
        for i in range(2):
            mu, mq, alpha, eta, stiffness = theta[i]
            u, v, uj = y[2 * i], y[2 * i + 1], y[2 * (1 - i)]
            out += [v, -2 * mu * v - stiffness * u - alpha * u**3 - mq * v * abs(v) + k * uj
                    + eta * u * force * math.cos(omega * t)]
        return out

    period = 2 * (2 * math.pi / omega)
    y0 = [u1, v1, u2, v2]
    end = solve_ivp(rhs, (0, period), y0, method="DOP853", rtol=1e-12, atol=1e-10).y[:, -1]
    scale = max(abs(u1), abs(u2))
    assert np.allclose(end[0::2], y0[0::2], atol=1e-4 * scale) and np.allclose(end[1::2], y0[1::2],
                                                                               atol=1e-4 * scale * w)


def test_coupled_harmonic_balance_sensitivity_to_k_matches_finite_differences():
    hb = CoupledHarmonicBalance()
    theta, k, force, omega = _theta(DEFAULT), DEFAULT.coupling_per_s2, 3.0, 2 * math.pi * 18.0
    x, sens = hb.solve(force, omega, theta, k, hb.start_vector(np.array([150.0, 0.0, 0.0, 470.0])))
    step = 1e-4 * k
    moved, _ = hb.solve(force, omega, theta, k + step, x)
    fd = (hb.first_harmonics(moved) - hb.first_harmonics(x)) / step
    assert np.allclose(fd, sens[:, 10], rtol=1e-3, atol=1e-6 * np.abs(sens[:, 10]).max())
    stiffness_step = 1e-6 * theta[0, 4]
    bumped = theta.copy()
    bumped[0, 4] += stiffness_step
    moved, _ = hb.solve(force, omega, bumped, k, x)
    fd = (hb.first_harmonics(moved) - hb.first_harmonics(x)) / stiffness_step
    assert np.allclose(fd, sens[:, 4], rtol=1e-3, atol=1e-6 * np.abs(sens[:, 4]).max())


def test_full_ode_fit_recovers_k_within_its_interval(coupled_round_trip):
    params, points, fit = coupled_round_trip
    k = params.coupling_per_s2
    assert not fit.excluded and len(fit.points) == len(points) >= 5
    estimate = fit.coupling_per_s2
    assert abs(estimate.value / k - 1) < 0.15 and estimate.contains(k), estimate
    assert abs(estimate.value / k - 1) < 0.01  # (far inside the acceptance: the model is exact)
    # The residuals are the noise: well below 1 % of the responses.
    assert np.sqrt(np.mean(fit.residuals_ue**2)) < 0.01 * np.mean([np.abs(p.amplitude_ue).max() for p in points])
    # The ODE's frequencies follow from the clamped ones and k.
    for tail in ("right", "left"):
        assert fit.natural_frequency_hz[tail].value == pytest.approx(params.tail(tail).natural_frequency_hz, rel=1e-3)
        assert fit.natural_frequency_hz[tail].contains(params.tail(tail).natural_frequency_hz)
    low, high = (m.value for m in fit.coupled_mode_frequency_hz)
    stiffness = np.array([[params.clamped_frequency_hz(t) ** 2 for t in ("right", "left")]]) * (2 * math.pi) ** 2
    exact = np.sqrt(np.linalg.eigvalsh([[stiffness[0, 0], -k], [-k, stiffness[0, 1]]])) / (2 * math.pi)
    assert (low, high) == pytest.approx(tuple(exact), rel=1e-4)


def test_first_order_theory_is_too_biased_for_k_so_the_full_ode_is_the_estimate(coupled_round_trip):
    # The choice the module docstring names: first-order (multiple-scales) output error is biased by several
    # per cent at these amplitudes -- beyond its own interval for the perturbed tails -- the full ODE is not.
    params, _, fit = coupled_round_trip
    k = params.coupling_per_s2
    first_error = abs(fit.first_order.value / k - 1)
    full_error = abs(fit.coupling_per_s2.value / k - 1)
    assert first_error > 0.03 and first_error > 10 * full_error
    if params is CASES["perturbed"]:
        assert not fit.first_order.contains(k)


def test_clamped_model_uncertainty_widens_the_interval_of_k(coupled_round_trip):
    params, points, exact = coupled_round_trip
    right, left = _models(params)
    # A 1e-4 relative standard error of each clamped W (a free decay's) propagated into k.
    uncertain = [ClampedTailModel(m.values, np.diag([0, 0, 0, 0, (2e-4 * m.values[4]) ** 2])) for m in (right, left)]
    fit = fit_coupling(points, *uncertain)
    assert fit.coupling_per_s2.value == pytest.approx(exact.coupling_per_s2.value, rel=1e-9)
    assert fit.coupling_per_s2.std > 2 * exact.coupling_per_s2.std and fit.input_variance_fraction > 0.5


def test_a_coupled_sweep_without_nontrivial_response_is_refused():
    trivial = [CoupledPoint(18.0, f, np.array([0.01 + 0j, 0.02 + 0j]), np.array([0.01, 0.01]), np.zeros(2))
               for f in (1.0, 1.5, 2.0)]
    with pytest.raises(ConfigError, match="the coupled sweep has no nontrivial response"):
        fit_coupling(trivial, *_models(DEFAULT))
    with pytest.raises(ConfigError, match="no measurement windows"):
        fit_coupling([], *_models(DEFAULT))
