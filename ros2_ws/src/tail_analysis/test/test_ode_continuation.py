"""Full-ODE continuation against independent methods.

Trivial-solution boundaries against DOP853 Floquet, stable points against long integration, the theory
discrepancy against an exact linear case.
"""

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from tail_analysis.closed_loop import CaseBatch, state_from_modulation
from tail_analysis.continuation import ContinuationSettings, trace_diagram
from tail_analysis.harmonic_balance import HarmonicBalanceSystem
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_analysis.ode_continuation import theory_discrepancy, trace_ode_diagram, trivial_instability_boundaries
from tail_analysis.ode_validation import ValidationSettings, check_points, integrate_points
from tail_common.parameters import load_plant_parameters
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients, escape_limits_ue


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


@functools.lru_cache(maxsize=4)
def _ode_diagram(case, window):
    theory = trace_diagram(ModulationSystem(PLANT, case), "frequency_hz", window)
    return trace_ode_diagram(PLANT, case, "frequency_hz", window, theory=theory)


def _validated(case, window, **settings):
    ode = _ode_diagram(case, window)
    v = ValidationSettings(**settings)
    return integrate_points(ode, check_points(ode, v), v)


def test_a_stable_run_gets_its_points_however_few_continuation_points_it_has():
    # Ask for more points than the run has continuation points: each is a periodic solution at its own
    # parameter (residual zero), stable, in order along the run and spread over it.
    ode = _ode_diagram(CaseConfig(case="primary_linear", amplitude_g=3.3, frequency_hz=9.2, gain=5.0), (8.8, 9.8))
    (branch,) = [b for b in ode.branches if b.stable.all()]
    count = len(branch.parameter) + 4
    points = check_points(ode, ValidationSettings(per_stable_run=count))
    assert len(points) == count and all(p.stable and p.branch == branch.id for p in points)
    values = np.array([p.parameter for p in points])
    assert (np.diff(values) > 0).all() or (np.diff(values) < 0).all()
    assert np.ptp(values) > 0.9 * np.ptp(branch.parameter)
    for p in points:
        s = ode.system.at("frequency_hz", p.parameter)
        assert np.abs(s.rhs(p.x)).max() < 1e-8 * max(1.0, np.abs(p.x).max())


def test_stable_runs_are_checked_up_to_their_bifurcations():
    # 3.2 g, 16-21 Hz: five points on every stable run, and each run's two ends at a limit of the check -- the
    # window edge, the slowest decay rate accepted, or the closest distance to a bifurcation -- not merely at
    # the continuation point nearest it.
    v = ValidationSettings(min_rate_per_s=0.5)
    ode = _ode_diagram(PARAMETRIC, (16.0, 21.0))
    by_branch = {}
    for p in check_points(ode, v):
        if p.stable:
            by_branch.setdefault(p.branch, []).append(p)
    assert len(by_branch) >= 3 and all(len(run) == v.per_stable_run for run in by_branch.values())
    at_rate = at_distance = 0
    for run in by_branch.values():
        for end in (run[0], run[-1]):
            if min(abs(end.parameter - edge) for edge in ode.parameter_range) < 1e-9:
                continue
            rate_limited = end.rate_per_s < 1.05 * v.min_rate_per_s
            distance_limited = end.distance_to_bifurcation < 1.1 * v.min_distance
            assert rate_limited or distance_limited, (end.branch, end.parameter, end.rate_per_s,
                                                      end.distance_to_bifurcation)
            at_rate += rate_limited
            at_distance += distance_limited
    assert at_rate >= 1 and at_distance >= 1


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


def test_saturation_at_3_3_g_first_order_stable_branch_has_no_stable_counterpart_in_the_ode():
    # Fig 7.1 (c) near the window's 10.5 Hz edge: first order has a stable saturated response (tails ~3 ue,
    # filters ~16 ue). The full ODE has none there: the discrepancy reports every stable theory point as matched
    # to an unstable ODE response, and, independently, the plant ODE integrated from the first-order state leaves
    # the potential well within half a second (the filters' u_f^2 feedback deflects the tails statically, which
    # softens the filters' stiffness w_f^2 - 4 w_f u_tail: a second-order effect first order drops).
    case = CaseConfig(case="primary_saturation", amplitude_g=3.3, frequency_hz=10.4, gain=1.0,
                      absorber_damping_ratio=0.2)
    theory = trace_diagram(ModulationSystem(PLANT, case), "frequency_hz", (10.2, 10.5))
    ode = trace_ode_diagram(PLANT, case, "frequency_hz", (10.2, 10.5), theory=theory)
    rows = [r for r in theory_discrepancy(theory, ode) if r.stable_matched]
    assert rows and all(r.stable_without_stable_counterpart == r.stable_matched for r in rows)
    (branch,) = [b for b in theory.branches if b.id == rows[0].branch]
    k = int(np.argmin(np.abs(branch.parameter - 10.4)))
    assert branch.stable[k] and branch.amplitudes_ue[k, 2:].min() > 1.0  # saturated: the filters respond
    at = case.with_parameter("frequency_hz", float(branch.parameter[k]))
    batch = CaseBatch(PLANT, [at])
    state = state_from_modulation(ModulationSystem(PLANT, at), branch.x[k])
    tr = integrate(ModelCoefficients.from_parameters(PLANT), tuple(np.array([v]) for v in state), 0.0, 0.5, 0.0005,
                   batch.forcing, record_every=10, feedback=batch.feedback,
                   escape_limits_ue=escape_limits_ue(PLANT, 1.25))
    assert tr.escaped[0]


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
    assert row.split(",")[-1] == "0"  # every stable first-order point has a stable ODE counterpart
    # Linear feedback at 1 g, near resonance: first order within a few per cent of the exact periodic response.
    assert 0.0 < worst < 0.05
    assert (o / "q.png").stat().st_size > 10_000
