"""Theory against direct simulation of the full ODE: stable branches, census of coexisting responses, sweeps."""

import numpy as np
import pytest

from tail_analysis.census import (
    DISSERTATION_TYPES,
    SimulationSettings,
    census,
    initial_grid,
    initial_random,
    steady_response,
    sweep,
)
from tail_analysis.cli.response_curves import main_census
from tail_analysis.closed_loop import state_from_modulation
from tail_analysis.continuation import trace_diagram
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_analysis.response_curves import compare
from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters

PLANT = load_plant_parameters()
#: 2.5 ms steps: RK4's artificial damping stays under 1 % of the tails' own at <= 3.2 g (minimum_rate_hz).
FAST = SimulationSettings(step_s=0.0025)


def _c(case, **kw):
    return CaseConfig(case=case, frequency_hz=kw.pop("frequency_hz", 9.2), **kw)


# (case, continuation range in Hz, points in Hz). Near resonance and at forcing where first-order theory holds.
AGREEING = [
    (_c("parametric", amplitude_g=3.2), (16.0, 21.0), (18.0, 19.0)),
    (_c("parametric_cubic", amplitude_g=3.2, gain=1e-6), (16.5, 20.5), (18.5,)),
    (_c("primary", amplitude_g=0.33), (8.8, 9.8), (9.2, 9.6)),
    (_c("primary", amplitude_g=1.65), (8.0, 10.0), (9.2,)),
    (_c("primary_linear", amplitude_g=3.3, gain=5.0), (8.8, 9.8), (9.2, 9.6)),
    (_c("primary_cubic", amplitude_g=1.65, gain=1e-6), (8.8, 9.8), (9.2, 9.6)),
    (_c("primary_ppf", amplitude_g=0.33, gain=0.01, absorber_damping_ratio=0.2), (8.7, 9.8), (8.8, 9.2, 9.6)),
    (_c("primary_ppf", amplitude_g=3.3, gain=0.5, absorber_damping_ratio=0.2), (8.8, 9.8), (9.2,)),
    (_c("primary_saturation", amplitude_g=0.33, gain=1.0, absorber_damping_ratio=0.2), (8.8, 9.5), (9.0, 9.135, 9.3)),
]


def _stable_points(specs):
    """Theory's stable states at the points of each spec: (cases, full-ODE initial states, amplitudes, spec index)."""
    cases, states, theory, owner = [], [], [], []
    for i, (case, rng, points) in enumerate(specs):
        d = trace_diagram(ModulationSystem(PLANT, case), "frequency_hz", rng)
        for f in points:
            for x, amps, _ in d.stable_states_at(f):
                c = case.with_parameter("frequency_hz", f)
                cases.append(c)
                states.append(state_from_modulation(ModulationSystem(PLANT, c), x))
                theory.append(amps)
                owner.append(i)
    return cases, np.array(states), theory, np.array(owner)


# Points where the first-order theory is expected to depart (large amplitude, near bifurcations); see README.
DEPARTING = [
    # (case, range, point, which tail, (low, high) relative difference)
    (_c("parametric", amplitude_g=3.2), (16.0, 21.0), 19.5, 1, (0.05, 0.15)),   # 0.2 Hz from the upper pitchfork
    (_c("primary", amplitude_g=1.65), (8.0, 10.0), 8.6, 1, (0.05, 0.25)),       # upper branch, 135 ue, near the fold
]
SEVENTEEN = (_c("parametric", amplitude_g=3.2), (16.0, 21.0), (17.0,))


@pytest.fixture(scope="module")
def theory_and_simulation():
    """Every theoretical stable state of AGREEING, DEPARTING and SEVENTEEN, simulated in one batch for 40 s."""
    specs = AGREEING + [(c, r, (f,)) for c, r, f, _, _ in DEPARTING] + [SEVENTEEN]
    cases, states, theory, owner = _stable_points(specs)
    amps, settled, escaped = steady_response(PLANT, cases, states, 40.0, FAST)
    return cases, theory, amps, settled, escaped, owner


def test_every_stable_branch_agrees_with_long_time_simulation_of_the_full_ode(theory_and_simulation):
    cases, theory, amps, settled, escaped, owner = theory_and_simulation
    rows = np.flatnonzero(owner < len(AGREEING))
    assert {cases[j].case for j in rows} == {"parametric", "parametric_cubic", "primary", "primary_linear",
                                             "primary_cubic", "primary_ppf", "primary_saturation"}
    assert not escaped[rows].any() and settled[rows].all()
    for j in rows:
        th, sim = theory[j], amps[j]
        rel = np.abs(sim[: len(th)] - th) / np.maximum(th, 1e-9)
        assert rel.max() < 0.05, (cases[j], th, sim)
    # The saturated tails stay at the absorber's level sqrt((zeta w_f)^2 + nu_f^2) in the simulation too.
    sat = [amps[j] for j in rows if cases[j].case == "primary_saturation"]
    assert sat and all(s[:2].max() < 7.0 and s[2:].min() > 4.0 for s in sat)


def test_where_the_theory_departs_the_difference_is_quantified(theory_and_simulation):
    cases, theory, amps, settled, _, owner = theory_and_simulation
    # 17 Hz, 3.2 g: the theory has four stable responses. Trivial and out of phase (191/599 ue) agree to 1 %, the
    # in-phase right-dominant one (166/80 ue) to 7 % (its left tail), and the in-phase left-dominant one (132/582 ue)
    # does not exist in the full ODE: started on it, the ODE goes to the out-of-phase response.
    rows = np.flatnonzero(owner == len(AGREEING) + len(DEPARTING))
    assert len(rows) == 4 and settled[rows].all()
    worst = sorted(float(np.max(np.abs(amps[j][:2] - theory[j]) / np.maximum(theory[j], 1.0))) for j in rows)
    assert worst[0] < 0.01 and worst[1] < 0.01
    assert 0.05 < worst[2] < 0.08
    assert worst[3] > 0.3
    for i, (case, rng, f, tail, (lo, hi)) in enumerate(DEPARTING):
        rows = np.flatnonzero(owner == len(AGREEING) + i)
        worst = max(abs(amps[j][tail] - theory[j][tail]) / theory[j][tail] for j in rows)
        assert lo < worst < hi, (case.case, f, worst)


@pytest.fixture(scope="module")
def census_17hz():
    case = CaseConfig(case="parametric", amplitude_g=3.2, frequency_hz=17.0)
    states = np.vstack([initial_grid((-220.0, 220.0), (-650.0, 650.0), 11, 11),
                        initial_random(PLANT, 80, seed=2, fraction_of_edge=0.4)])
    return census(PLANT, case, states, FAST)


def test_census_near_17hz_finds_at_least_three_coexisting_responses_including_the_trivial(census_17hz):
    result = census_17hz
    settled = [a for a in result.attractors if a.dissertation_type]
    assert len(settled) >= 3
    assert "trivial" in {a.kind for a in settled}
    assert sum(a.basin_fraction for a in result.attractors) == pytest.approx(1.0)
    assert len({a.dissertation_type for a in settled}) >= 3
    assert {a.dissertation_type for a in settled} <= set(DISSERTATION_TYPES)
    # The dominant responses have the phase relation the base found (test_plant_physics): in and out of phase.
    relations = {a.phase_relation for a in settled if a.kind != "trivial"}
    assert relations == {"in phase", "out of phase"}


def test_every_census_attractor_lies_on_a_stable_branch_of_the_continuation(census_17hz):
    # None missed: each simulated steady response has a stable theoretical counterpart at 17 Hz. At these
    # amplitudes (right tail 165-190 ue, well edge 303 ue) first order is good to ~7 % (README).
    d = trace_diagram(ModulationSystem(PLANT, census_17hz.case), "frequency_hz", (16.0, 21.0),
                      seeds=[(17.0, a.x) for a in census_17hz.attractors if a.dissertation_type])
    for a in census_17hz.attractors:
        if a.dissertation_type and a.kind != "trivial":
            rel, _ = compare(d, 17.0, a.amplitudes_ue)
            assert rel < 0.08, (a.kind, a.amplitudes_ue)


@pytest.fixture(scope="module")
def sweeps():
    cases = [CaseConfig(case="parametric", amplitude_g=3.2, frequency_hz=17.0),
             CaseConfig(case="parametric_cubic", amplitude_g=3.2, frequency_hz=17.0, gain=1e-6),
             CaseConfig(case="primary", amplitude_g=1.0, frequency_hz=8.8),
             CaseConfig(case="primary_linear", amplitude_g=3.3, frequency_hz=8.8, gain=5.0),
             CaseConfig(case="primary_cubic", amplitude_g=1.65, frequency_hz=8.8, gain=1e-6),
             CaseConfig(case="primary_ppf", amplitude_g=0.33, frequency_hz=8.8, gain=0.01, absorber_damping_ratio=0.2)]
    values = np.array([np.linspace(16.91, 17.24, 12)] * 2 + [np.linspace(8.64, 8.94, 12)] * 4)
    settings = SimulationSettings(step_s=0.0025, settle_s=12.0, measure_s=3.0)
    result = sweep(PLANT, cases, "frequency_hz", values, settings)
    diagrams = [trace_diagram(ModulationSystem(PLANT, c), "frequency_hz", (v[0] - 0.5, v[-1] + 0.5))
                for c, v in zip(cases, values)]
    return result, diagrams


def _jump(parameter, amplitudes, factor=1.5):
    """(before, after) parameter of the largest relative jump of the larger tail amplitude, or None."""
    a = np.maximum(amplitudes[:, :2].max(axis=1), 1.0)
    ratio = np.maximum(a[1:] / a[:-1], a[:-1] / a[1:])
    k = int(np.argmax(ratio))
    return (parameter[k], parameter[k + 1]) if ratio[k] > factor else None


def test_sweep_jumps_sit_at_the_continuation_folds_and_pitchforks(sweeps):
    result, diagrams = sweeps
    # Parametric, open loop: the up sweep leaves the trivial response at the subcritical pitchfork.
    bp = min(sp.parameter for sp in diagrams[0].bifurcations("branch_point") if np.abs(sp.x).max() == 0.0)
    jump = _jump(*result.curve(0, "up"))
    assert jump is not None and min(abs(j - bp) for j in jump) <= 0.1
    # Primary, open loop (1 g): up sweep jumps up at the upper fold, down sweep jumps down at the lower one.
    folds = sorted(sp.parameter for sp in diagrams[2].bifurcations("fold"))
    assert len(folds) == 2
    up, down = _jump(*result.curve(2, "up")), _jump(*result.curve(2, "down"))
    assert up is not None and down is not None
    assert min(abs(j - folds[1]) for j in up) <= 0.1
    assert min(abs(j - folds[0]) for j in down) <= 0.1


def test_feedback_removes_the_jumps_in_simulation_as_in_theory(sweeps):
    result, diagrams = sweeps
    # Parametric cubic feedback (1e-6): supercritical onset; primary with linear (5 1/s), cubic (1e-6) feedback or
    # PPF (0.01): single-valued, no bifurcation at all. Either way the up and down sweeps coincide (no
    # hysteresis), while open loop they do not.
    assert all(not diagrams[k].bifurcations() for k in (3, 4, 5))

    def hysteresis_ue(sweep_id, margin_hz=0.05):
        # Steps within 0.05 Hz of a bifurcation are left out: there the dwell is shorter than the critical slowing
        # down of the response (a transient, not a second branch).
        f, up = result.curve(sweep_id, "up")
        _, down = result.curve(sweep_id, "down")
        special = [sp.parameter for sp in diagrams[sweep_id].bifurcations()]
        away = np.array([min((abs(x - b) for b in special), default=1.0) > margin_hz for x in f])
        return np.abs(up[away, :2] - down[::-1][away, :2]).max()

    assert hysteresis_ue(0, 0.0) > 100.0 and hysteresis_ue(2, 0.0) > 30.0
    assert all(hysteresis_ue(k) < 2.0 for k in (1, 3, 4, 5))


def test_census_command_reports_basins_and_refuses_bad_input(tmp_path, capsys):
    presets = tmp_path / "p.yaml"
    presets.write_text("presets:\n  c:\n    case: parametric\n    range: [16.0, 21.0]\n    base: {amplitude_g: 3.2}\n"
                       "    census_points: [18.0]\n    grid: {right_ue: [-100.0, 100.0], left_ue: [-300.0, 300.0], "
                       "points: [4, 4]}\n    simulation: {step_s: 0.0025, max_duration_s: 20.0}\n")
    assert main_census(["c", "--presets", str(presets), "--output-dir", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "out of phase" in out and "basin" in out
    assert (tmp_path / "o" / "c_basins.png").stat().st_size > 10_000
    rows = (tmp_path / "o" / "c_attractors.csv").read_text().splitlines()
    assert rows[0].startswith("attractor,kind") and len(rows) >= 2
    assert main_census(["c", "--presets", str(presets), "--sweep", "--output-dir", str(tmp_path / "s")]) == 2
    assert "has no sweep" in capsys.readouterr().err
    with pytest.raises(ConfigError):
        census(PLANT, CaseConfig(case="parametric", amplitude_g=3.0, frequency_hz=18.0), np.zeros((0, 4)))
    with pytest.raises(ConfigError, match="too coarse"):
        census(PLANT, CaseConfig(case="parametric", amplitude_g=3.0, frequency_hz=18.0), np.zeros((1, 4)),
               SimulationSettings(step_s=0.02))


def test_overlay_command_puts_theory_and_simulation_in_one_picture(tmp_path, capsys):
    from tail_analysis.cli.response_curves import main_overlay

    presets = tmp_path / "p.yaml"
    presets.write_text(
        "presets:\n  o:\n    case: primary\n    range: [8.8, 9.8]\n    base: {amplitude_g: 0.33}\n"
        "    census_points: [9.2]\n    grid: {right_ue: [-40.0, 40.0], left_ue: [-40.0, 40.0], points: [3, 3]}\n"
        "    sweep: {from: 9.1, to: 9.3, step: 0.1}\n"
        "    simulation: {step_s: 0.0025, settle_s: 30.0, measure_s: 3.0, max_duration_s: 30.0}\n")
    assert main_overlay(["o", "--presets", str(presets), "--output-dir", str(tmp_path)]) == 0
    rows = (tmp_path / "o_comparison.csv").read_text().splitlines()[1:]
    sources = [r.split(",")[0] for r in rows]
    assert "census" in sources and "sweep up" in sources and "sweep down" in sources
    # Weak forcing near resonance: the simulated points sit on the theory's stable curve.
    assert max(float(r.split(",")[-1]) for r in rows) < 0.05
    assert (tmp_path / "o_overlay.png").stat().st_size > 10_000
    assert "difference" in capsys.readouterr().out


def test_feedback_in_the_batch_engine_is_exact_linear_velocity_feedback_equals_added_damping():
    # -G u' on the true velocity is the ODE with 2 mu + G: the batch engine's feedback path must agree to rounding.
    from tail_analysis.closed_loop import CaseBatch
    from tail_model.integrator import integrate
    from tail_model.model import ModelCoefficients

    cases = [CaseConfig(case="parametric_linear", amplitude_g=3.0, frequency_hz=18.0, gain=g) for g in (0.5, 2.0)]
    batch = CaseBatch(PLANT, cases)
    u0 = (np.array([50.0, -80.0]), np.zeros(2), np.array([10.0, 200.0]), np.zeros(2))
    with_feedback = integrate(ModelCoefficients.from_parameters(PLANT), u0, 0.0, 2.0, 0.0005, batch.forcing,
                              record_every=400, feedback=batch.feedback)
    damped = ModelCoefficients.stack([ModelCoefficients.from_parameters(
        PLANT.replace(right={"linear_damping_per_s": PLANT.right.linear_damping_per_s + g / 2},
                      left={"linear_damping_per_s": PLANT.left.linear_damping_per_s + g / 2})) for g in (0.5, 2.0)])
    plain = integrate(damped, u0, 0.0, 2.0, 0.0005, batch.forcing, record_every=400)
    np.testing.assert_allclose(with_feedback.state, plain.state, rtol=1e-10, atol=1e-9)
    assert np.abs(with_feedback.state[-1, 0]).max() > 10.0
