"""Harmonic balance of the full ODE.

Exact Jacobians, exact linear responses, closure under DOP853, Floquet multipliers.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tail_analysis.continuation import trace_diagram
from tail_analysis.equilibria import newton
from tail_analysis.harmonic_balance import HarmonicBalanceSettings, HarmonicBalanceSystem
from tail_analysis.modulation import CASES, PARAMETERS, CaseConfig, ModulationSystem
from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_model.model import ModelCoefficients, derivatives


PLANT = load_plant_parameters()
SMALL = HarmonicBalanceSettings(harmonics=5, samples=64, floquet_steps=64)


def _case(name, **kw):
    freq = 18.0 if name.startswith("parametric") else 9.2
    gain = {"linear_velocity": 5.0, "cubic_velocity": 1e-6, "ppf": 0.3, "saturation": 0.5, "none": 0.0}[CASES[name][1]]
    return CaseConfig(**{"case": name, "amplitude_g": 1.0, "frequency_hz": freq, "gain": gain, **kw})


@pytest.mark.parametrize("clamped", ["none", "left"])
@pytest.mark.parametrize("name", sorted(CASES))
def test_analytic_jacobian_and_parameter_derivatives_match_central_differences(name, clamped):
    case = _case(name, clamped_tail=clamped, controlled_tails="right" if clamped == "left" else "both")
    system = HarmonicBalanceSystem(PLANT, case, SMALL)
    x = np.random.default_rng(3).normal(scale=30.0, size=system.dimension)
    h = 1e-4
    numeric = np.column_stack([(system.rhs(x + h * e) - system.rhs(x - h * e)) / (2 * h)
                               for e in np.eye(system.dimension)])
    jac = system.jacobian(x)
    assert np.abs(jac - numeric).max() <= 1e-7 * np.abs(jac).max()
    for par in PARAMETERS:
        value = case.parameter(par)
        dv = 1e-5 * max(abs(value), 1.0)
        numeric = (system.at(par, value + dv, checked=False).rhs(x)
                   - system.at(par, value - dv, checked=False).rhs(x)) / (2 * dv)
        scale = max(np.abs(numeric).max(), 1e-9)
        assert np.abs(system.parameter_derivative(x, par) - numeric).max() <= 1e-6 * scale, par


def test_linear_primary_response_is_the_exact_frequency_response_of_the_two_tail_system():
    # Without the nonlinearities the periodic response is (K - W^2 M + i W C)^-1 F exactly; harmonic balance must
    # give it to rounding, and its Floquet exponents must be the real parts of the linear system's eigenvalues.
    linear = PLANT.replace(right={"cubic_stiffness_per_s2_ue2": 0.0, "quadratic_damping_per_ue": 0.0},
                           left={"cubic_stiffness_per_s2_ue2": 0.0, "quadratic_damping_per_ue": 0.0})
    c = ModelCoefficients.from_parameters(linear)
    stiffness = np.array([[c.stiffness_1, -c.coupling], [-c.coupling, c.stiffness_2]])
    damping = np.diag([c.two_mu_1, c.two_mu_2])
    state = np.block([[np.zeros((2, 2)), np.eye(2)], [-stiffness, -damping]])
    for f in (8.7, 9.09, 9.3, 9.9):
        case = CaseConfig(case="primary", amplitude_g=1.0, frequency_hz=f, exciter_phase_rad=(0.0, 0.7))
        system = HarmonicBalanceSystem(linear, case, SMALL)
        x = newton(system.rhs, system.jacobian, np.zeros(system.dimension), tol=1e-13, scale=100.0)
        w = 2 * math.pi * f
        force = linear.exciter_force_ue_per_s2_per_g * np.exp(1j * np.array([0.0, 0.7]))
        response = np.linalg.solve(stiffness - w * w * np.eye(2) + 1j * w * damping, force)
        np.testing.assert_allclose(system.harmonic_amplitudes(x, 1), np.abs(response), rtol=1e-9)
        np.testing.assert_allclose(system.amplitudes(x), np.abs(response), rtol=1e-9)
        exps = np.sort(system.stability_eigenvalues(x).real)
        np.testing.assert_allclose(exps, np.sort(np.linalg.eigvals(state).real), rtol=1e-6)


def _model_rhs(case):
    c = ModelCoefficients.from_parameters(PLANT)
    w = 2 * math.pi * case.frequency_hz

    def rhs(t, z):
        return np.array(derivatives(c, z[0], z[1], z[2], z[3], case.amplitude_g * math.cos(w * t), 0.0, 0.0))

    return rhs


@pytest.fixture(scope="module")
def parametric_solution():
    """The large out-of-phase response at 3.2 g, 18 Hz, from its first-order state."""
    case = CaseConfig(case="parametric", amplitude_g=3.2, frequency_hz=18.0)
    d = trace_diagram(ModulationSystem(PLANT, case), "frequency_hz", (16.0, 21.0), )
    (x_mod, _, _), = [s for s in d.stable_states_at(18.0) if s[1].max() > 100.0]
    system = HarmonicBalanceSystem(PLANT, case)
    x = newton(system.rhs, system.jacobian, system.from_modulation(x_mod), tol=1e-12, scale=100.0)
    return case, system, x


def test_the_periodic_solution_closes_under_dop853_integration_of_the_plant_model(parametric_solution):
    # Independent of the harmonic balance: tail_model.model.derivatives integrated over one response period.
    case, system, x = parametric_solution
    z0 = system.ode_state(x)[:4]
    sol = solve_ivp(_model_rhs(case), (0.0, system.period_s), z0, method="DOP853", rtol=1e-12, atol=1e-9)
    scale = np.array([1.0, system.omega] * 2) * system.peak_ue(x).repeat(2)
    assert np.abs((sol.y[:, -1] - z0) / scale).max() < 1e-4
    # The response harmonic carries the first-order amplitude; the truncation (7 harmonics) is converged.
    finer = HarmonicBalanceSystem(PLANT, case, HarmonicBalanceSettings(harmonics=13, samples=128))
    xf = np.zeros(finer.dimension)
    xf.reshape(2, -1)[:, : system.n_terms] = x.reshape(2, -1)
    xf = newton(finer.rhs, finer.jacobian, xf, tol=1e-12, scale=100.0)
    np.testing.assert_allclose(finer.amplitudes(xf), system.amplitudes(x), rtol=2e-5)


def test_floquet_multipliers_agree_with_the_variational_equations_integrated_by_dop853(parametric_solution):
    case, system, x = parametric_solution
    rhs = _model_rhs(case)

    def variational(t, y):
        z, phi = y[:4], y[4:].reshape(4, 4)
        jac = np.empty((4, 4))
        for j in range(4):
            h = 1e-6 * max(1.0, abs(z[j]))
            e = np.zeros(4)
            e[j] = h
            jac[:, j] = (rhs(t, z + e) - rhs(t, z - e)) / (2 * h)
        return np.concatenate([rhs(t, z), (jac @ phi).ravel()])

    y0 = np.concatenate([system.ode_state(x)[:4], np.eye(4).ravel()])
    sol = solve_ivp(variational, (0.0, system.period_s), y0, method="DOP853", rtol=1e-11, atol=1e-9)
    reference = np.sort(np.abs(np.linalg.eigvals(sol.y[4:, -1].reshape(4, 4))))
    ours = np.sort(np.abs(np.exp(system.stability_eigenvalues(x) * system.period_s)))
    np.testing.assert_allclose(ours, reference, rtol=1e-4)
    assert reference.max() < 1.0  # stable, as the simulations find it


def test_symmetric_images_are_solutions(parametric_solution):
    _, system, x = parametric_solution
    images = system.symmetric_images(x)
    assert len(images) == 3  # u -> -u, the shift by an excitation period, and both
    for img in images:
        assert np.abs(system.rhs(img)).max() < 1e-8 * np.abs(system.jacobian(x)).max() * np.abs(x).max()
        np.testing.assert_allclose(system.amplitudes(img), system.amplitudes(x), rtol=1e-12)
    # The response has odd harmonics only: it is fixed by the combination of the two (flip and shift).
    assert any(np.abs(img - x).max() < 1e-9 * np.abs(x).max() for img in images)


def test_too_few_samples_for_the_harmonics_are_refused():
    with pytest.raises(ConfigError, match="aliases"):
        HarmonicBalanceSettings(harmonics=9, samples=32)
