"""Full-ODE continuation against independent methods.

Trivial-solution boundaries against DOP853 Floquet, stable points against long integration, the theory
discrepancy against an exact linear case.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from tail_analysis.continuation import ContinuationSettings, trace_diagram
from tail_analysis.harmonic_balance import HarmonicBalanceSystem
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_analysis.ode_continuation import theory_discrepancy, trace_ode_diagram, trivial_instability_boundaries
from tail_analysis.ode_validation import ValidationSettings, check_points, integrate_points
from tail_common.parameters import load_plant_parameters
from tail_model.model import ModelCoefficients


PLANT = load_plant_parameters()
PARAMETRIC = CaseConfig(case="parametric", amplitude_g=3.2, frequency_hz=18.0)


def _excitation_monodromy(frequency_hz):
    """Monodromy of the ODE linearised at u = 0 over one excitation period, by DOP853.

    Independent of the harmonic balance: the linear part of tail_model's model, the quadratic damping having
    no linear part.
    """
    c = ModelCoefficients.from_parameters(PLANT)
    w = 2 * math.pi * frequency_hz
    k = np.array([[c.stiffness_1, -c.coupling], [-c.coupling, c.stiffness_2]])
    eta = np.diag([c.eta_1, c.eta_2])
    damping = np.diag([c.two_mu_1, c.two_mu_2])

    def rhs(t, y):
        phi = y.reshape(4, 4)
        a = np.block([[np.zeros((2, 2)), np.eye(2)],
                      [-k + eta * PARAMETRIC.amplitude_g * math.cos(w * t), -damping]])
        return (a @ phi).ravel()

    sol = solve_ivp(rhs, (0.0, 1.0 / frequency_hz), np.eye(4).ravel(), method="DOP853", rtol=1e-11, atol=1e-12)
    return sol.y[:, -1].reshape(4, 4)


def _multiplier_at_minus_one(frequency_hz):
    """det(M + I): zero where a Floquet multiplier of the trivial solution is -1."""
    return float(np.real(np.linalg.det(_excitation_monodromy(frequency_hz) + np.eye(4))))


def _multiplier_at_plus_one(frequency_hz):
    """det(M - I): zero where a Floquet multiplier of the trivial solution is +1."""
    return float(np.real(np.linalg.det(_excitation_monodromy(frequency_hz) - np.eye(4))))


def _largest_multiplier_off_unit_circle(frequency_hz):
    """max |mu| - 1 of the trivial solution's Floquet multipliers."""
    return float(np.abs(np.linalg.eigvals(_excitation_monodromy(frequency_hz))).max() - 1.0)


@pytest.fixture(scope="module")
def trivial_branch():
    """The ODE's trivial branch over the principal tongues (only the trivial branch: max_branches = 1)."""
    d = trace_ode_diagram(PLANT, PARAMETRIC, "frequency_hz", (16.5, 20.5), ContinuationSettings(max_branches=1))
    return d.branches[0]


def test_the_trivial_solutions_branch_points_are_where_a_multiplier_passes_minus_one(trivial_branch):
    # The principal tongues' edges: a Floquet multiplier over the excitation period through -1 (a subharmonic).
    located = [sp.parameter for sp in trivial_branch.special if sp.kind == "branch_point"]
    assert len(located) == 4
    for f in located:
        reference = brentq(_multiplier_at_minus_one, f - 2e-3, f + 2e-3, xtol=1e-7)
        assert abs(f - reference) < 1e-4, (f, reference)
    # Between the outer edges the trivial solution is unstable, outside stable (Floquet along the branch).
    lam = trivial_branch.parameter
    inside = (lam > min(located) + 1e-3) & (lam < max(located) - 1e-3)
    outside = (lam < min(located) - 1e-3) | (lam > max(located) + 1e-3)
    assert not trivial_branch.stable[inside].any() and trivial_branch.stable[outside].all()


def test_complex_pair_and_harmonic_tongues_of_the_trivial_solution_agree_with_dop853():
    # Near Omega = W the ODE (not the first-order theory) has harmonic tongues (a multiplier through +1 over the
    # excitation period) and a combination tongue where a complex pair leaves the unit circle.
    system = HarmonicBalanceSystem(PLANT, PARAMETRIC)
    boundaries = trivial_instability_boundaries(system, (8.9, 9.4), scan_step_hz=0.005)
    kinds = [b.kind for b in boundaries]
    assert kinds.count("neimark_sacker") == 2 and kinds.count("branch_point") >= 2
    for b in boundaries:
        g = _largest_multiplier_off_unit_circle if b.kind == "neimark_sacker" else _multiplier_at_plus_one
        reference = brentq(g, b.parameter - 2e-3, b.parameter + 2e-3, xtol=1e-7)
        assert abs(b.parameter - reference) < 1e-4, (b, reference)
        mu = np.linalg.eigvals(_excitation_monodromy(b.parameter))
        crossing = mu[np.argmin(np.abs(np.abs(mu) - 1.0))]
        assert (abs(crossing.imag) > 1e-3) == (b.kind == "neimark_sacker")


def _validated(case, window, **settings):
    theory = trace_diagram(ModulationSystem(PLANT, case), "frequency_hz", window)
    ode = trace_ode_diagram(PLANT, case, "frequency_hz", window, theory=theory)
    v = ValidationSettings(**settings)
    return integrate_points(ode, check_points(ode, v), v)


def test_stable_periodic_responses_agree_with_long_time_integration_primary_with_feedback():
    # Linear velocity feedback damps transients fast: five points along the single stable branch, both ends included.
    points = _validated(CaseConfig(case="primary_linear", amplitude_g=3.3, frequency_hz=9.2, gain=5.0), (8.8, 9.8),
                        min_duration_s=5.0)
    assert len(points) == 5 and all(p.stable for p in points)
    assert all(p.relative_difference < 0.005 and p.agrees for p in points)


def test_parametric_stable_and_unstable_responses_agree_with_integration():
    # 3.2 g, open loop, 16-21 Hz: the stable out-of-phase branch down to where it leaves the window and unstable ones.
    points = _validated(PARAMETRIC, (16.0, 21.0), min_rate_per_s=0.5, per_stable_run=3, min_duration_s=5.0,
                        max_duration_s=10.0)
    stable = [p for p in points if p.stable]
    unstable = [p for p in points if not p.stable]
    assert len(stable) >= 3 and len(unstable) >= 2
    assert all(p.agrees for p in points), [(p.parameter, p.stable, p.relative_difference, p.decay_ratio)
                                           for p in points if not p.agrees]
    assert max(p.relative_difference for p in stable) < 0.005


def test_theory_discrepancy_of_a_linear_plant_is_the_first_order_error_of_its_exact_response():
    # Without nonlinearities both responses are known in closed form: the first-order one (the modulation
    # equations' linear solve) and the exact one of the two-tail ODE; the reported largest difference must be
    # the one computed from them at the same points.
    linear = PLANT.replace(right={"cubic_stiffness_per_s2_ue2": 0.0, "quadratic_damping_per_ue": 0.0},
                           left={"cubic_stiffness_per_s2_ue2": 0.0, "quadratic_damping_per_ue": 0.0})
    case = CaseConfig(case="primary", amplitude_g=0.33, frequency_hz=9.2)
    theory = trace_diagram(ModulationSystem(linear, case), "frequency_hz", (8.5, 9.9))
    ode = trace_ode_diagram(linear, case, "frequency_hz", (8.5, 9.9), theory=theory)
    (row,) = theory_discrepancy(theory, ode, max_points_per_branch=25)
    c = ModelCoefficients.from_parameters(linear)
    k = np.array([[c.stiffness_1, -c.coupling], [-c.coupling, c.stiffness_2]])
    damping = np.diag([c.two_mu_1, c.two_mu_2])
    b = theory.branches[0]
    rows = np.unique(np.linspace(0, len(b.parameter) - 1, 25).astype(int))
    worst = 0.0
    for i in rows:
        w = 2 * math.pi * b.parameter[i]
        exact = np.abs(np.linalg.solve(k - w * w * np.eye(2) + 1j * w * damping,
                                       np.full(2, 0.33 * linear.exciter_force_ue_per_s2_per_g)))
        worst = max(worst, np.abs(b.amplitudes_ue[i] - exact).max() / max(exact.max(), b.amplitudes_ue[i].max()))
    assert row.matched == row.points == len(rows)
    assert row.max_relative == pytest.approx(worst, rel=1e-6)


def test_response_curves_draws_theory_and_ode_and_reports_the_discrepancy_per_branch(tmp_path, capsys):
    from tail_analysis.cli.response_curves import main_curves

    presets = tmp_path / "p.yaml"
    presets.write_text("presets:\n  q:\n    case: primary_linear\n    range: [8.9, 9.5]\n"
                       "    base: {amplitude_g: 1.0, gain: 5.0}\n    continuation: {newton_seed_values: 1}\n")
    assert main_curves(["q", "--presets", str(presets), "--output-dir", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "full ODE, 1 branches" in out and "first order vs ODE, branch 0: largest difference" in out
    o = tmp_path / "o"
    ode_rows = (o / "q_ode.csv").read_text().splitlines()
    assert ode_rows[0].startswith("curve,branch,frequency_hz,right_amplitude_ue") and len(ode_rows) > 10
    (row,) = (o / "q_discrepancy.csv").read_text().splitlines()[1:]
    worst = float(row.split(",")[5])
    # Linear feedback at 1 g, near resonance: first order within a few per cent of the exact periodic response.
    assert 0.0 < worst < 0.05
    assert (o / "q.png").stat().st_size > 10_000
