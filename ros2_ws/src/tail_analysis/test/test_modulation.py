"""Modulation equations: analytic Jacobians, the C1 quadratic damping, and closed forms of the uncoupled tail."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tail_analysis.continuation import ContinuationSettings, trace_diagram
from tail_analysis.equilibria import classify, solve_equilibrium
from tail_analysis.modulation import (
    CASES,
    PARAMETERS,
    CaseConfig,
    ModulationSystem,
    duffing_backbone_rad_s,
    duffing_folds,
    single_tail_forcing,
)
from tail_common.errors import ConfigError, ConvergenceError
from tail_common.parameters import load_plant_parameters

PLANT = load_plant_parameters()


def _case(name, **kw):
    freq = 18.0 if name.startswith("parametric") else 9.2
    gain = {"linear_velocity": 5.0, "cubic_velocity": 1e-6, "ppf": 0.3, "saturation": 0.5, "none": 0.0}[CASES[name][1]]
    return CaseConfig(**{"case": name, "amplitude_g": 1.0, "frequency_hz": freq, "gain": gain, **kw})


@pytest.mark.parametrize("name", sorted(CASES))
def test_analytic_jacobian_and_parameter_derivatives_match_central_differences(name):
    system = ModulationSystem(PLANT, _case(name))
    rng = np.random.default_rng(3)
    x = rng.normal(scale=40.0, size=system.dimension)
    jac = system.jacobian(x)
    h = 1e-4
    numeric = np.column_stack([(system.rhs(x + h * e) - system.rhs(x - h * e)) / (2 * h)
                               for e in np.eye(system.dimension)])
    assert np.abs(jac - numeric).max() <= 1e-7 * np.abs(jac).max()
    for par in PARAMETERS:
        value = system.case.parameter(par)
        dv = 1e-3 * max(abs(value), 1.0)
        # Forward difference (gains start at 0); f is affine in each parameter, so it is exact up to rounding.
        numeric = (system.at(par, value + 2 * dv).rhs(x) - system.at(par, value + dv).rhs(x)) / dv
        analytic = system.parameter_derivative(x, par)
        assert np.abs(analytic - numeric).max() <= 1e-7 * max(np.abs(numeric).max(), 1e-9), par


@pytest.mark.parametrize("name", ["parametric", "primary_saturation"])
def test_shifted_system_equals_a_rebuilt_one(name):
    # at(..., checked=False) shifts the affine coefficients instead of rebuilding: both must agree.
    system = ModulationSystem(PLANT, _case(name))
    x = np.linspace(-30.0, 50.0, system.dimension)
    for par, value in (("frequency_hz", system.case.frequency_hz + 0.37), ("amplitude_g", 2.3), ("gain", 0.7)):
        fast = system.at(par, value, checked=False)
        slow = system.at(par, value)
        np.testing.assert_allclose(fast.rhs(x), slow.rhs(x), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(fast.jacobian(x), slow.jacobian(x), rtol=1e-12, atol=1e-9)


def test_quadratic_damping_is_c1_at_the_origin_and_its_jacobian_is_exact_there():
    system = ModulationSystem(PLANT, _case("parametric"))
    zero = np.zeros(4)
    jac0 = system.jacobian(zero)
    # At B = 0 only the linear terms remain: the same Jacobian as without quadratic damping.
    no_drag = PLANT.replace(right={"quadratic_damping_per_ue": 0.0}, left={"quadratic_damping_per_ue": 0.0})
    np.testing.assert_allclose(jac0, ModulationSystem(no_drag, _case("parametric")).jacobian(zero), rtol=0, atol=1e-15)
    # One-sided difference quotients converge to it linearly (C1, not C2): error / h is bounded and nonzero.
    e = np.array([0.6, -0.8, 0.0, 0.0])
    errors = []
    for h in (1e-2, 1e-3, 1e-4):
        quotient = (system.rhs(h * e) - system.rhs(zero)) / h
        errors.append(np.abs(quotient - jac0 @ e).max())
    # (the cubic terms add O(h^2) to the quotient: the ratios are 10 to within O(h))
    assert errors[0] / errors[1] == pytest.approx(10.0, rel=1e-2)
    assert errors[1] / errors[2] == pytest.approx(10.0, rel=1e-3)
    # The Jacobian is continuous at 0: at |x| = 1e-9 it differs by O(1e-9).
    assert np.abs(system.jacobian(1e-9 * e) - jac0).max() < 1e-9


def _clamped(plant, **kw):
    return CaseConfig(case="parametric", amplitude_g=1.0, frequency_hz=18.3, clamped_tail="left", **kw)


@pytest.mark.parametrize("coupling", [87.0, 0.0])
def test_single_tail_force_response_equals_the_closed_form(coupling):
    # Eqs 2.33-2.35: one tail (the other clamped; with k = 0 also uncoupled), parametric at 18.3 Hz.
    plant = PLANT.replace(coupling_per_s2=coupling)
    system = ModulationSystem(plant, _clamped(plant))
    W = system.linear_frequency_rad_s(0)
    nu = math.pi * 18.3 - W
    tail = plant.right
    diagram = trace_diagram(system, "amplitude_g", (0.0, 6.0), ContinuationSettings(newton_seed_values=0))
    nontrivial = [b for b in diagram.branches if b.amplitudes_ue.max() > 1.0]
    assert nontrivial
    checked = 0
    for b in nontrivial:
        a = b.amplitudes_ue[:, 0]
        ok = a > 1e-6
        closed = single_tail_forcing(tail, W, nu, a[ok], "parametric")
        np.testing.assert_allclose(b.parameter[ok], closed, rtol=1e-8)
        checked += ok.sum()
    assert checked > 50
    # The pitchfork off the trivial solution sits at the closed form's a -> 0 limit, (4 W / eta) sqrt(mu^2 + nu^2).
    (bp,) = diagram.bifurcations("branch_point")
    assert bp.parameter == pytest.approx(4 * W * math.hypot(tail.linear_damping_per_s, nu)
                                         / tail.parametric_gain_per_s2_g, rel=1e-8)


def test_duffing_primary_resonance_reproduces_backbone_and_fold_positions():
    # Right tail alone, no quadratic damping: x'' + 2 mu x' + W^2 x + alpha x^3 = F cos(Omega t). The damping is
    # raised to 0.5 1/s so that both folds fall near 9 Hz (with the identified 0.0136 1/s the peak is at 2851 ue).
    plant = PLANT.replace(right={"quadratic_damping_per_ue": 0.0, "linear_damping_per_s": 0.5})
    case = CaseConfig(case="primary", amplitude_g=0.5, frequency_hz=9.0, clamped_tail="left")
    system = ModulationSystem(plant, case)
    W = system.linear_frequency_rad_s(0)
    mu, alpha = plant.right.linear_damping_per_s, plant.right.cubic_stiffness_per_s2_ue2
    force = 0.5 * plant.exciter_force_ue_per_s2_per_g
    diagram = trace_diagram(system, "frequency_hz", (8.6, 9.6), ContinuationSettings(newton_seed_values=0))
    folds = sorted((2 * math.pi * sp.parameter - W, sp.amplitudes_ue[0]) for sp in diagram.bifurcations("fold"))
    expected = duffing_folds(alpha, W, mu, force)
    assert len(folds) == len(expected) == 2
    for (nu, a), (nu_e, a_e) in zip(folds, expected):
        assert nu == pytest.approx(nu_e, rel=1e-8)
        assert a == pytest.approx(a_e, rel=1e-6)
    # Every point satisfies a^2 ((nu - kappa a^2)^2 + mu^2) = f^2, and the peak lies on the backbone at a = f / mu.
    (b,) = diagram.branches
    a = b.amplitudes_ue[:, 0]
    nu = 2 * math.pi * b.parameter - W
    f = force / (2 * W)
    np.testing.assert_allclose(a * np.hypot(nu - duffing_backbone_rad_s(alpha, W, a), mu), f, rtol=1e-8)
    k = int(np.argmax(a))
    assert a[k] == pytest.approx(f / mu, rel=1e-3)
    # The curve crosses the backbone at its peak: nu - kappa a^2 changes sign between the neighbours of the maximum.
    off = nu - duffing_backbone_rad_s(alpha, W, a)
    assert off[k - 1] * off[k + 1] < 0


def test_linear_velocity_feedback_adds_half_its_gain_to_the_damping():
    # Eq 5.33 generalised: the closed form with mu_e = mu + G/2 + quadratic damping, single tail.
    case = CaseConfig(case="primary_linear", amplitude_g=1.0, frequency_hz=9.3, gain=5.0, clamped_tail="left")
    system = ModulationSystem(PLANT, case)
    eq = solve_equilibrium(system, np.array([50.0, 0.0]))
    W = system.linear_frequency_rad_s(0)
    a = eq.amplitudes_ue[0]
    closed = single_tail_forcing(PLANT.right, W, 2 * math.pi * 9.3 - W, a, "primary",
                                 PLANT.exciter_force_ue_per_s2_per_g, linear_gain=5.0)
    assert closed == pytest.approx(1.0, rel=1e-10)
    assert eq.stable and eq.kind in ("stable node", "stable focus")


def test_modulation_equilibrium_at_18hz_3g_matches_the_full_ode_of_the_main_job():
    # The base's direct simulation (tests/test_plant_physics.py, main job): about 153 and 462 ue, out of phase.
    system = ModulationSystem(PLANT, CaseConfig(case="parametric", amplitude_g=3.0, frequency_hz=18.0))
    # As the dissertation did: integrate the modulation equations from a small pluck, then Newton.
    settled = solve_ivp(lambda t, x: system.rhs(x), (0.0, 200.0), [5.0, 0.0, 0.0, 0.0], rtol=1e-9, atol=1e-9).y[:, -1]
    eq = solve_equilibrium(system, settled)
    assert eq.stable
    assert eq.amplitudes_ue == pytest.approx([152.9, 462.3], rel=5e-3)
    p1, q1, p2, q2 = eq.x
    assert p1 * p2 + q1 * q2 < 0  # out of phase


def test_classification_follows_appendix_a():
    assert classify(np.array([-1.0, -2.0])) == "stable node"
    assert classify(np.array([-1 + 2j, -1 - 2j])) == "stable focus"
    assert classify(np.array([1.0, -2.0])) == "saddle"
    assert classify(np.array([1 + 1j, 1 - 1j])) == "unstable focus"
    assert classify(np.array([2.0, 1.0])) == "unstable node"
    assert classify(np.array([0.0, -1.0])) == "nonhyperbolic"


def test_bad_cases_and_starts_fail_with_one_line_messages():
    with pytest.raises(ConfigError, match="case"):
        CaseConfig(case="primary_pid", amplitude_g=1.0, frequency_hz=9.0)
    with pytest.raises(ConfigError, match="continuation parameter"):
        ModulationSystem(PLANT, _case("primary")).parameter_derivative(np.zeros(4), "damping")
    # A start far outside any basin of Newton's method: a NaN-free, one-line refusal.
    system = ModulationSystem(PLANT, _case("primary"))
    with pytest.raises(ConvergenceError) as err:
        solve_equilibrium(system, np.array([1e12, -1e12, 1e12, 1e12]))
    assert "\n" not in str(err.value) and "primary" in str(err.value)
