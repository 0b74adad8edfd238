"""Continuation: bifurcations against independent results, cubic feedback (ch. 3.3-3.4), saturation (ch. 7.5), CLI."""

import csv
import subprocess

import numpy as np
import pytest

from tail_analysis.cli.response_curves import main_curves
from tail_analysis.continuation import ContinuationSettings, trace_diagram
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_analysis.response_curves import load_presets
from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_common.testing import installed_executable
from tail_model.testing import floquet_threshold_g

PLANT = load_plant_parameters()


def _diagram(case, parameter, rng, **settings):
    return trace_diagram(ModulationSystem(PLANT, case), parameter, rng, ContinuationSettings(**settings))


def test_pitchfork_off_the_trivial_solution_agrees_with_the_floquet_threshold_of_the_full_ode():
    # Independent: Floquet multipliers of the linearised full ODE over one period (test_plant_physics).
    d = _diagram(CaseConfig(case="parametric", amplitude_g=1.0, frequency_hz=18.0), "amplitude_g", (0.0, 2.0),
                 newton_seed_values=0)
    first = min(sp.parameter for sp in d.bifurcations("branch_point"))
    # First-order theory: a few per cent off an exact linear threshold of 0.51 g.
    assert first == pytest.approx(floquet_threshold_g(PLANT, 18.0), rel=0.03)


@pytest.fixture(scope="module")
def cubic_feedback_diagrams():
    case = CaseConfig(case="parametric_cubic", amplitude_g=3.2, frequency_hz=18.0)
    return {g: _diagram(case.replace(gain=g), "frequency_hz", (15.0, 21.0)) for g in (0.0, 1e-7, 1e-6)}


def _band_hz(diagram):
    """Frequencies (grid) at which a stable nontrivial response exists."""
    grid = np.arange(15.0, 21.0, 0.05)
    on = [f for f in grid if any(a[:2].max() > 1.0 for _, a, _ in diagram.stable_states_at(f))]
    return min(on), max(on), len(on)


def test_cubic_velocity_feedback_turns_the_subcritical_pitchfork_supercritical_and_narrows_the_band(
        cubic_feedback_diagrams):
    open_loop, mid, high = (cubic_feedback_diagrams[g] for g in (0.0, 1e-7, 1e-6))

    def pitchforks(d):
        return {round(sp.parameter, 4): sp.criticality for sp in d.bifurcations("branch_point")
                if np.abs(sp.x).max() == 0.0}

    # The trivial solution's pitchforks do not move with the gain (cubic terms vanish there)...
    assert pitchforks(open_loop).keys() == pitchforks(high).keys()
    lowest = min(pitchforks(open_loop))
    # ...but the lowest one, where the trivial solution is lost on an up sweep, changes its nature.
    assert pitchforks(open_loop)[lowest] == "subcritical"
    assert pitchforks(high)[lowest] == "supercritical"
    # Open loop: the branch from it folds back within a few ue (a hard onset); with G = 1e-6 it grows stably
    # beyond a fold pair under 2 ue (resolved by the 0.05-ue steps near the trivial solution; the pair vanishes
    # at a cusp slightly above this gain).

    def emanating(d):
        (b,) = [b for b in d.branches if np.abs(b.x[0]).max() == 0.0
                and b.parameter[0] == pytest.approx(lowest, abs=1e-4)
                and len(b.parameter) > 1 and b.origin.startswith("branch point")]
        return b

    b_open, b_high = emanating(open_loop), emanating(high)
    assert any(sp.kind == "fold" and sp.amplitudes_ue.max() < 5.0 for sp in b_open.special)
    small_folds = [sp for sp in b_high.special if sp.kind == "fold" and sp.amplitudes_ue.max() < 20.0]
    assert len(small_folds) == 2 and all(sp.amplitudes_ue.max() < 2.0 for sp in small_folds)
    assert abs(small_folds[0].parameter - small_folds[1].parameter) < 1e-5
    # Stable from beyond the fold pair up to 20 ue.
    amp = b_high.amplitudes_ue.max(axis=1)
    rows = (amp > 2.0) & (amp < 20.0) & (np.arange(len(amp)) < int(np.argmax(amp >= 20.0)))
    assert rows.sum() > 5 and b_high.stable[rows].all()
    # The band of nontrivial response narrows and the amplitudes fall as the gain grows.
    bands = [_band_hz(d) for d in (open_loop, mid, high)]
    # (bounded below by the pitchforks of the trivial solution, which no cubic gain moves)
    assert bands[0][2] > bands[1][2] >= bands[2][2]
    assert bands[2][0] > bands[0][0] + 1.0
    peaks = [max(b.amplitudes_ue[b.stable].max(initial=0.0) for b in d.branches) for d in (open_loop, mid, high)]
    assert peaks[0] > peaks[1] > peaks[2]


def test_cubic_feedback_removes_the_hysteresis_of_the_force_response():
    # Fig 3.1 preset point (17 Hz): open loop a subcritical pitchfork and a fold below it; G = 1e-6: neither.
    case = CaseConfig(case="parametric_cubic", amplitude_g=3.0, frequency_hz=17.0)
    open_loop = _diagram(case, "amplitude_g", (2.0, 5.0), newton_seed_values=2)
    closed = _diagram(case.replace(gain=1e-6), "amplitude_g", (2.0, 5.0), newton_seed_values=2)
    bp_open = [sp for sp in open_loop.bifurcations("branch_point") if np.abs(sp.x).max() == 0.0]
    bp_closed = [sp for sp in closed.bifurcations("branch_point") if np.abs(sp.x).max() == 0.0]
    lowest = min(bp_open, key=lambda sp: sp.parameter)
    assert lowest.criticality == "subcritical"
    folds = [sp.parameter for sp in open_loop.bifurcations("fold") if sp.amplitudes_ue.max() > 5.0]
    assert folds and min(folds) < lowest.parameter  # jump up at the pitchfork, down at a lower fold
    assert min(bp_closed, key=lambda sp: sp.parameter).criticality == "supercritical"
    assert min(sp.parameter for sp in bp_closed) == pytest.approx(lowest.parameter, rel=1e-9)


def test_saturation_absorber_force_response_is_flat_above_the_saturation_level():
    # Ch. 7.5. Tuned absorbers: once saturated, each tail's amplitude is sqrt((zeta w_f)^2 + nu_f^2) whatever F.
    case = CaseConfig(case="primary_saturation", amplitude_g=1.0, frequency_hz=9.135, gain=1.0,
                      absorber_damping_ratio=0.01)
    d = _diagram(case, "amplitude_g", (0.0, 3.3), newton_seed_values=2)
    system = ModulationSystem(PLANT, case)
    level = 0.01 * system.absorber_frequency_rad_s(0)
    saturated = [b for b in d.branches
                 if (b.stable & (b.parameter > 0.1)).any()
                 and b.amplitudes_ue[b.stable & (b.parameter > 0.1), 2:].min() > 1.0]
    assert saturated
    for b in saturated:
        rows = b.stable & (b.parameter > 0.1)
        assert rows.sum() > 10
        # Tails flat to the accuracy of the continuation, absorbers growing with F.
        np.testing.assert_allclose(b.amplitudes_ue[rows, :2], level, rtol=1e-8)
        order = np.argsort(b.parameter[rows])
        assert (np.diff(b.amplitudes_ue[rows][order, 2]) > -1e-9).all()
        assert b.amplitudes_ue[rows, 2].max() > 3 * b.amplitudes_ue[rows, 2].min()
    # Below saturation the absorbers are at rest and the tails respond linearly: the semi-trivial branch grows with F.
    resting = [b for b in d.branches if np.abs(b.x[:, 4:]).max() == 0.0]
    assert resting and resting[0].amplitudes_ue[:, :2].max() > 10 * level


def test_empty_range_and_unknown_parameter_are_refused():
    system = ModulationSystem(PLANT, CaseConfig(case="parametric", amplitude_g=3.0, frequency_hz=18.0))
    with pytest.raises(ConfigError, match="empty"):
        trace_diagram(system, "frequency_hz", (18.0, 18.0))
    with pytest.raises(ConfigError, match="unknown"):
        trace_diagram(system, "damping", (0.0, 1.0))
    with pytest.raises(ConfigError, match="amplitude_g"):
        trace_diagram(system, "amplitude_g", (-1.0, 1.0))  # outside the case's accepted range


def test_every_shipped_preset_loads():
    presets = load_presets()
    assert {"fig2_11", "fig3_1", "fig3_2", "fig5_1", "fig5_2", "fig5_3", "fig6_1", "fig6_5", "fig7_1",
            "fig7_7"} <= set(presets)
    assert [lab for lab, _ in presets["fig5_2"].curves] == ["(a) G = 0", "(b) G = 5", "(c) G = 11", "(d) G = 17",
                                                            "(e) G = 23"]


def _bad_preset(tmp_path, body):
    path = tmp_path / "presets.yaml"
    path.write_text("presets:\n" + body)
    return path


@pytest.mark.parametrize("body, message", [
    ("  p:\n    case: primary_pid\n    range: [8.0, 10.0]\n    base: {amplitude_g: 1.0}\n", "case"),
    ("  p:\n    case: primary\n    range: [9.0, 9.0]\n    base: {amplitude_g: 1.0}\n", "empty"),
    ("  p:\n    case: primary\n    range: [8.0, 10.0]\n    base: {amplitude_g: 1.0}\n"
     "    start: {value: 9.0, x: [1.0e12, -1.0e12, 1.0e12, 1.0e12]}\n", "no equilibrium"),
    # Exciting far above the well edges everywhere: no branch starts inside the model's validity.
    ("  p:\n    case: primary\n    range: [9.2, 9.3]\n    base: {amplitude_g: 200.0}\n", "well edge"),
])
def test_bad_presets_end_with_one_line_and_exit_2_and_write_nothing(tmp_path, capsys, body, message):
    out = tmp_path / "out"
    code = main_curves(["p", "--presets", str(_bad_preset(tmp_path, body)), "--output-dir", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


def test_unknown_preset_through_the_installed_command(tmp_path):
    exe = installed_executable("tail_analysis", "response_curves")
    res = subprocess.run([str(exe), "fig99", "--output-dir", str(tmp_path / "o")], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2
    assert "preset 'fig99' is unknown" in res.stderr and res.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_response_curves_command_writes_data_and_plot(tmp_path):
    assert main_curves(["fig5_4", "--theory-only", "--output-dir", str(tmp_path)]) == 0
    rows = list(csv.DictReader(open(tmp_path / "fig5_4.csv")))
    assert {r["curve"] for r in rows} == {"(a) G = 0", "(b) G = 5", "(c) G = 11"}
    # Linear velocity feedback lowers the response at every forcing: compare the curves at F = 3.3 g.
    top = {r["curve"]: float(r["right_amplitude_ue"]) for r in rows if abs(float(r["amplitude_g"]) - 3.3) < 1e-9}
    assert top["(a) G = 0"] > top["(b) G = 5"] > top["(c) G = 11"]
    assert (tmp_path / "fig5_4.png").stat().st_size > 10_000
    data = np.load(tmp_path / "fig5_4.npz")
    assert data["amplitudes_ue"].shape == (len(rows), 2)
