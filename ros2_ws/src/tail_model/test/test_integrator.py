"""Fixed-step RK4 against an independent tight-tolerance reference, its order, batch mode and escapes."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tail_common.parameters import load_plant_parameters
from tail_model.integrator import RK4_STABLE_WH, integrate, minimum_rate_hz, stiffest_frequency_rad_s
from tail_model.model import ModelCoefficients, derivatives, escape_limits_ue

PARAMS = load_plant_parameters()
COEFF = ModelCoefficients.from_parameters(PARAMS)
F_G, W = 3.0, 2 * math.pi * 18.0


def shaker(t):
    return F_G * np.cos(W * t), 0.0, 0.0


def reference(state0, duration_s, coeff=COEFF):
    """DOP853 at rtol 1e-12 of the same ODE (its own evaluation of the right-hand side)."""

    def rhs(t, y):
        return derivatives(coeff, *y, F_G * math.cos(W * t), 0.0, 0.0)

    sol = solve_ivp(rhs, (0.0, duration_s), state0, method="DOP853", rtol=1e-12, atol=1e-9)
    return sol.y[:, -1]


def rk4(state0, duration_s, step_s, coeff=COEFF):
    return integrate(coeff, state0, 0.0, duration_s, step_s, shaker, record_every=10**9).final_state


def test_rk4_matches_dop853_reference_at_the_rig_step():
    # Growing parametric response from a pluck: strongly nonlinear by the end (~150/460 ue).
    state0 = (5.0, 0.0, 0.0, 0.0)
    ref = reference(state0, 8.0)
    got = rk4(state0, 8.0, 0.0005)
    scale = np.abs(ref[[0, 2]]).max()
    assert np.abs(got[[0, 2]] - ref[[0, 2]]).max() / scale < 1e-5


def test_rk4_error_falls_at_fourth_order_on_a_smooth_model():
    # Without the quadratic damping the right-hand side is smooth and RK4 shows its order.
    smooth = ModelCoefficients.from_parameters(
        PARAMS.replace(right={"quadratic_damping_per_ue": 0.0}, left={"quadratic_damping_per_ue": 0.0}))
    state0 = (50.0, 0.0, -20.0, 0.0)
    ref = reference(state0, 2.0, smooth)
    errors = [np.abs(rk4(state0, 2.0, h, smooth)[[0, 2]] - ref[[0, 2]]).max() for h in (0.002, 0.001, 0.0005)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    # Halving the step of a 4th-order method divides the error by 2^4 = 16 (3rd order: 8, 5th: 32).
    assert all(12.0 < r < 20.0 for r in ratios), (errors, ratios)


def test_batch_equals_separate_runs():
    u1 = np.array([5.0, -30.0, 0.0])
    u2 = np.array([0.0, 10.0, 2.0])
    zero = np.zeros(3)
    batch = integrate(COEFF, (u1, zero, u2, zero), 0.0, 1.0, 0.0005, shaker, record_every=100)
    for i in range(3):
        single = integrate(COEFF, (u1[i], 0.0, u2[i], 0.0), 0.0, 1.0, 0.0005, shaker, record_every=100)
        np.testing.assert_allclose(batch.state[:, :, i], single.state, rtol=1e-12, atol=1e-12)


def test_batch_over_parameter_sets():
    """One trajectory per coefficient set: each equals a run with that set alone."""
    sets = [PARAMS, PARAMS.replace(coupling_per_s2=0.0), PARAMS.replace(right={"parametric_gain_per_s2_g": 0.0})]
    stacked = ModelCoefficients.stack([ModelCoefficients.from_parameters(p) for p in sets])
    batch = integrate(stacked, (np.full(3, 5.0), np.zeros(3), np.zeros(3), np.zeros(3)), 0.0, 2.0, 0.0005, shaker,
                      record_every=1000)
    for i, p in enumerate(sets):
        single = integrate(ModelCoefficients.from_parameters(p), (5.0, 0.0, 0.0, 0.0), 0.0, 2.0, 0.0005, shaker,
                           record_every=1000)
        np.testing.assert_allclose(batch.state[:, :, i], single.state, rtol=1e-12, atol=1e-12)
    assert not np.allclose(batch.state[-1, :, 0], batch.state[-1, :, 1])


def test_escape_is_a_fault_never_nan():
    limits = escape_limits_ue(PARAMS, 1.25)
    # Right tail released beyond its well edge (~303 ue): it escapes; the others stay.
    u1 = np.array([320.0, 100.0, 0.0])
    u2 = np.array([0.0, 0.0, 1500.0])  # left edge ~1056 ue
    zero = np.zeros(3)
    tr = integrate(COEFF, (u1, zero, u2, zero), 0.0, 2.0, 0.0005, lambda t: (0.0, 0.0, 0.0),
                   record_every=10, escape_limits_ue=limits)
    assert np.isfinite(tr.state).all()
    assert list(tr.escaped) == [True, False, True]
    assert list(tr.escaped_tail) == [0, -1, 1]
    assert tr.escaped_at_s[0] < 0.5 and np.isnan(tr.escaped_at_s[1])
    # A frozen trajectory keeps its last state inside the limit.
    assert abs(tr.state[-1, 0, 0]) <= limits[0]


def test_minimum_rate_meets_its_stability_and_fidelity_criteria():
    w = stiffest_frequency_rad_s(PARAMS, 10.0)
    rate = minimum_rate_hz(PARAMS, 10.0)
    wh = w / rate
    assert wh <= RK4_STABLE_WH
    # RK4's exact amplification for y' = i w y at the minimum rate, against physical damping per step.
    z = 1j * wh
    amplification = abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
    artificial = 1.0 - amplification
    physical = min(PARAMS.right.linear_damping_per_s, PARAMS.left.linear_damping_per_s) / rate
    assert artificial == pytest.approx(0.01 * physical, rel=0.05)
