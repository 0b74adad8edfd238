"""Parameter studies on Dask (issue 17): the census as reference, determinism, resume, failures, measures."""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from tail_analysis.census import SimulationSettings, census
from tail_analysis.modulation import CaseConfig
from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_identification.pipeline import IdentificationRun, identify, report_rows
from tail_identification.plan import PlanSettings, identification_plan
from tail_model.rig import RigConfig, describe
from tail_model.simulation import simulate
from tail_studies import runner as study_runner
from tail_studies.cli.run_study import main as run_study_main
from tail_studies.measures import measure_chunk
from tail_studies.runner import read_results, run_study
from tail_studies.spec import expand_design, study_from_mapping
from tail_studies.summary import coverage_table, wilson_interval

PLANT = load_plant_parameters()
# Points at 17 Hz, 3.2 g that end on three different responses (trivial, in phase, left-dominant out of phase).
RIGHT_UE, LEFT_UE = [-5.0, 160.0, 175.0, 240.0], [3.0, 80.0, 95.0, -600.0]
BASIN = {"name": "basin_test", "case": {"case": "parametric", "amplitude_g": 3.2, "frequency_hz": 17.0},
         "design": {"kind": "grid", "axes": {"right_strain_ue": {"values": RIGHT_UE},
                                             "left_strain_ue": {"values": LEFT_UE}}},
         "measures": ["attractor_class"], "simulation": {"step_s": 0.0025}, "chunk_points": 3}


def _steady_spec(name: str, points: int = 6, chunk_points: int = 2, settle_s: float = 2.0) -> dict:
    """A cheap study (short fixed-duration runs of cubic feedback): for the runner's mechanics."""
    return {"name": name, "case": {"case": "parametric_cubic", "amplitude_g": 3.0, "frequency_hz": 18.0},
            "design": {"kind": "grid", "axes": {"gain": {"from": 1e-5, "to": 1e-3, "points": points,
                                                         "spacing": "log"},
                                                "amplitude_g": {"values": [2.5, 3.0]}}},
            "measures": ["steady_amplitude", "peak_voltage"], "simulation": {"step_s": 0.0025},
            "run": {"settle_s": settle_s, "measure_s": 1.0}, "chunk_points": chunk_points}


@pytest.fixture(scope="module")
def threads_cluster():
    """An in-process cluster of 3 single-threaded workers (fast to start; tasks still run concurrently)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=3, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        yield client


@pytest.fixture(scope="module")
def one_worker():
    """An in-process cluster of one worker (chunks run one at a time, in order)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        yield client


@pytest.fixture(scope="module")
def basin_tables(tmp_path_factory, one_worker, threads_cluster):
    """The basin study on 1 worker (in order) and on 3 workers (chunks finishing in any order)."""
    spec = study_from_mapping(BASIN)
    one = run_study(spec, tmp_path_factory.mktemp("one"), client=one_worker, progress=False)
    several = run_study(spec, tmp_path_factory.mktemp("several"), client=threads_cluster, progress=False)
    return spec, read_results(one.results_path)[0], read_results(several.results_path)[0]


def test_basin_map_classes_are_the_census_classes_on_the_same_points(basin_tables):
    spec, table, _ = basin_tables
    u1, u2 = np.meshgrid(RIGHT_UE, LEFT_UE, indexing="ij")
    states = np.column_stack([u1.ravel(), np.zeros(u1.size), u2.ravel(), np.zeros(u1.size)])
    reference = census(PLANT, CaseConfig(case="parametric", amplitude_g=3.2, frequency_hz=17.0), states,
                       SimulationSettings(step_s=0.0025))
    kinds = [reference.attractors[i].kind for i in reference.attractor_of]
    # The study's grid is the census's grid, point by point (first axis slowest).
    np.testing.assert_array_equal(table[["right_strain_ue", "left_strain_ue"]].to_numpy(), states[:, [0, 2]])
    assert list(table["attractor_class"]) == kinds
    fractions = table["attractor_class"].value_counts(normalize=True).to_dict()
    census_fractions = {}
    for a in reference.attractors:
        census_fractions[a.kind] = census_fractions.get(a.kind, 0.0) + a.basin_fraction
    assert fractions == pytest.approx(census_fractions, abs=1e-12)
    assert {"trivial", "in phase", "left-dominant, out of phase"} <= set(fractions)
    # Per-point amplitudes are the census attractors' members.
    for i, a in enumerate(reference.attractors):
        if a.dissertation_type:
            rows = table[reference.attractor_of == i]
            assert rows["right_amplitude_ue"].mean() == pytest.approx(a.amplitudes_ue[0], rel=1e-12)


def test_basin_map_is_identical_with_one_and_several_workers(basin_tables):
    _, one, several = basin_tables
    pd.testing.assert_frame_equal(one, several, check_exact=True)


def test_a_finished_chunk_is_never_recomputed_and_an_interrupted_study_resumes(tmp_path, one_worker,
                                                                               threads_cluster):
    spec = study_from_mapping(_steady_spec("resume", points=3, chunk_points=1))
    # A budget that is over after the first finished chunk stops the study there (one worker: the chunk
    # queued behind the running one still finishes and is kept).
    first = run_study(spec, tmp_path, client=one_worker, progress=False, time_budget_s=1e-6)
    assert not first.complete and 1 <= first.computed_chunks < first.n_chunks
    partial, meta = read_results(tmp_path)
    assert meta["complete"] is False and len(partial) == meta["chunks_done"] == first.computed_chunks
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "chunks").glob("*.parquet")}
    second = run_study(spec, tmp_path, client=threads_cluster, progress=False)
    assert second.complete and second.reused_chunks == first.computed_chunks
    assert second.computed_chunks == second.n_chunks - first.computed_chunks
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "chunks").glob("*.parquet")
            if p.name in stamps} == stamps
    third = run_study(spec, tmp_path, client=threads_cluster, progress=False)
    assert third.computed_chunks == 0 and third.reused_chunks == third.n_chunks
    table, meta = read_results(tmp_path)
    assert meta["complete"] is True and len(table) == 6 and list(table["point_id"]) == list(range(6))
    assert meta["sha256"] and meta["versions"]["dask"] and meta["source"]["name"] == "resume"
    other = study_from_mapping(_steady_spec("resume", points=3, chunk_points=2))
    with pytest.raises(ConfigError, match="holds another study"):
        run_study(other, tmp_path, client=threads_cluster, progress=False)


def test_a_failed_chunk_is_reported_with_its_points_and_retried_once(tmp_path, threads_cluster, monkeypatch):
    spec = study_from_mapping(_steady_spec("failing", points=8, chunk_points=3))
    attempts: dict = {}
    real = study_runner.measure_chunk

    def flaky(spec_, points):
        first = int(points["point_id"].iloc[0])
        attempts[first] = attempts.get(first, 0) + 1
        if first == 3 and attempts[first] == 1:
            raise RuntimeError("transient: worker ran out of memory")
        if first == 9:
            raise RuntimeError("persistent failure")
        return real(spec_, points)

    monkeypatch.setattr(study_runner, "measure_chunk", flaky)  # the in-process workers run this module
    lines: list = []
    result = run_study(spec, tmp_path, client=threads_cluster, progress=False, log=lines.append)
    assert attempts[3] == 2 and attempts[9] == 2 and attempts[0] == 1
    assert list(result.failed_chunks) == [3] and not result.complete
    assert result.failed_chunks[3]["points"] == [9, 11]
    assert any("chunk 1 failed" in line and "points 3..5" in line and "retrying once" in line for line in lines)
    assert any("chunk 3 failed again" in line and "points 9..11" in line and "gain 0.00013895..0.00026827" in line
               and "amplitude_g 2.5..3" in line for line in lines)
    table, meta = read_results(tmp_path)
    assert sorted(table["point_id"]) == [i for i in range(16) if not 9 <= i <= 11]
    assert (tmp_path / "failed_chunks.json").exists()


def test_killing_a_worker_mid_study_recomputes_the_lost_chunk(tmp_path):
    from distributed import Client, LocalCluster

    spec = study_from_mapping(_steady_spec("kill", points=4, chunk_points=2, settle_s=4.0))
    points = expand_design(spec)
    reference = points.merge(measure_chunk(spec, points), on="point_id")  # all points in one batch
    killed: dict = {}

    def kill_a_busy_worker(client):
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            busy = {w: keys for w, keys in client.processing().items() if keys}
            if busy:
                worker, keys = next(iter(busy.items()))
                pid = client.run(os.getpid, workers=[worker])[worker]
                os.kill(pid, signal.SIGKILL)
                killed.update(worker=worker, keys=list(keys))
                return
            time.sleep(0.05)

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        killer = threading.Thread(target=kill_a_busy_worker, args=(client,))
        killer.start()
        result = run_study(spec, tmp_path, client=client, progress=False)
        killer.join()
    assert killed["keys"], "no chunk was running when the worker was killed"
    assert result.complete and not result.failed_chunks and result.computed_chunks == result.n_chunks
    table, _ = read_results(tmp_path)
    pd.testing.assert_frame_equal(table, reference.sort_values("point_id").reset_index(drop=True), check_exact=True)


def test_a_points_result_does_not_depend_on_the_other_points_of_its_chunk():
    # Mixed excitation frequencies (the fits' recording interval follows the batch's highest response
    # frequency) and gains: every point alone gives what it gives among the others, to the last bit.
    spec = study_from_mapping({**_steady_spec("alone"), "measures": ["steady_amplitude", "settling_time",
                                                                     "peak_voltage", "suppression"],
                               "design": {"kind": "grid", "axes": {"frequency_hz": {"values": [17.0, 18.0, 18.6]},
                                                                   "gain": {"values": [1e-5, 1e-4]}}}})
    points = expand_design(spec)
    together = measure_chunk(spec, points)
    alone = pd.concat([measure_chunk(spec, points.iloc[[i]].reset_index(drop=True)) for i in range(len(points))],
                      ignore_index=True)
    pd.testing.assert_frame_equal(together, alone, check_exact=True)


def test_fixed_duration_measures_match_the_linear_tail_at_resonance(tmp_path):
    # Right tail alone (left clamped), linear (no cubic, no quadratic damping), exciter at its clamped frequency
    # W, linear velocity feedback G: from rest u = a (1 - exp(-s t)) sin(W t) with s = mu + G/2 and
    # a = F_d / (2 s W); V = G u' / K; P = C V dV/dt has mean |P| = C V0^2 W / pi.
    linear = {"right.cubic_stiffness_per_s2_ue2": 0.0, "right.quadratic_damping_per_ue": 0.0}
    w_hz = PLANT.clamped_frequency_hz("right")
    gain = 4.0
    spec = study_from_mapping({
        "name": "linear", "plants": {"linear": {"set": linear}},
        "case": {"case": "primary_linear", "amplitude_g": 0.2, "frequency_hz": w_hz, "clamped_tail": "left",
                 "controlled_tails": "right"},
        "design": {"kind": "grid", "axes": {"gain": {"values": [gain]}}},
        "measures": ["steady_amplitude", "settling_time", "peak_voltage", "mean_power"],
        "simulation": {"step_s": 0.0025}, "run": {"settle_s": 4.0, "measure_s": 2.0, "pluck_ue": 0.0}})
    row = measure_chunk(spec, expand_design(spec)).iloc[0]
    plant = spec.plant("linear")
    W = 2 * math.pi * w_hz
    s = plant.right.linear_damping_per_s + gain / 2
    force = plant.exciter_force_ue_per_s2_per_g * 0.2
    amplitude = force / (2 * s * W)
    assert row["right_amplitude_ue"] == pytest.approx(amplitude, rel=2e-3)
    v0 = gain * W * amplitude / plant.right.actuator_gain_ue_per_s2_v
    assert row["right_peak_voltage_v"] == pytest.approx(v0, rel=4e-3)  # 44 samples per period: <= 0.25 % low
    from tail_controllers.settings import PowerSettings

    assert row["right_mean_power_w"] == pytest.approx(PowerSettings().capacitance_f * v0 ** 2 * W / math.pi, rel=5e-3)
    # The envelope's deviation a exp(-s t) falls below 10 % at ln(10) / s; the two-period window reports the
    # end of the window, about one period later.
    expected = math.log(10.0) / s + 1.0 / w_hz
    assert row["right_settling_time_s"] == pytest.approx(expected, abs=0.6 / w_hz)
    assert row["left_amplitude_ue"] == 0.0 and row["left_peak_voltage_v"] == 0.0
    assert bool(row["steady"]) and not bool(row["escaped"])


def test_suppression_is_the_ratio_to_the_open_loop_twin_run_in_the_same_batch():
    # Linear, heavily damped tails (settle in seconds): the closed loop adds G/2 to the damping, so at
    # resonance of the clamped tail the ratio is s_open / s_closed.
    plants = {"damped": {"set": {"right.cubic_stiffness_per_s2_ue2": 0.0, "right.quadratic_damping_per_ue": 0.0,
                                 "right.linear_damping_per_s": 1.0}}}
    spec = study_from_mapping({
        "name": "suppression", "plants": plants,
        "case": {"case": "primary_linear", "amplitude_g": 0.2, "frequency_hz": PLANT.clamped_frequency_hz("right"),
                 "clamped_tail": "left", "controlled_tails": "right"},
        "design": {"kind": "grid", "axes": {"gain": {"values": [2.0, 6.0]}}},
        "measures": ["suppression"], "simulation": {"step_s": 0.0025},
        "run": {"settle_s": 8.0, "measure_s": 2.0, "pluck_ue": 0.0}})
    table = measure_chunk(spec, expand_design(spec))
    for gain, ratio in zip((2.0, 6.0), table["right_suppression"]):
        assert ratio == pytest.approx(1.0 / (1.0 + gain / 2.0), rel=3e-3)
    assert table["left_suppression"].isna().all()  # the clamped tail has no open-loop response to divide by


def test_identification_points_are_the_pipeline_with_the_points_seeds():
    # A short plan (the study's identification settings) so that both paths run in seconds.
    short = {"sweep_points": 5, "decay_s": 30.0, "coupled_points": 3, "coupled_settle_s": 4.0}
    spec = study_from_mapping({"name": "ident", "design": {"kind": "grid", "axes": {"seed": {"values": [6]}}},
                               "measures": ["identification_estimates"], "identification": short})
    table = measure_chunk(spec, expand_design(spec))
    settings = PlanSettings(seed=6, **short)
    runs = []
    for experiment in identification_plan(PLANT, settings):  # its own seeds: 6, 7, 8
        rig = RigConfig(**{k.split(".", 1)[1]: tuple(v) if isinstance(v, list) else v
                           for k, v in experiment.rig.items()})
        result = simulate(PLANT, rig, experiment.program, experiment.duration_s)
        runs.append(IdentificationRun.from_record(experiment.name, result, experiment.program,
                                                  describe(rig, f"study {experiment.name}"), PLANT, rig))
    rows = report_rows(identify(runs, base=PLANT), PLANT)
    assert list(table["parameter"]) == [r["parameter"] for r in rows]
    np.testing.assert_array_equal(table["estimate"], [r["estimate"].value for r in rows])
    np.testing.assert_array_equal(table["contains"], [r["contains"] for r in rows])
    assert (table["status"] == "ok").all()


def test_coverage_uses_the_wilson_interval_and_flags_a_parameter_whose_intervals_are_too_narrow():
    for k, n in ((190, 200), (200, 200), (150, 200), (3, 10)):
        expected = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((expected.low, expected.high), abs=1e-12)
    rng = np.random.default_rng(0)
    n = 400
    z = rng.standard_normal(n)
    honest = {"contains": np.abs(z) <= 1.96, "z": z}
    narrow = {"contains": np.abs(2.0 * z) <= 1.96, "z": 2.0 * z}  # intervals half as wide as the scatter
    table = pd.concat([pd.DataFrame({"point_id": np.arange(n), "parameter": name, "status": "ok", "estimate": 1.0,
                                     "true": 1.0, **cols}) for name, cols in (("honest", honest), ("narrow", narrow))])
    cov = coverage_table(table).set_index("parameter")
    assert cov.loc["honest", "consistent"] and not cov.loc["narrow", "consistent"]
    assert cov.loc["narrow", "coverage"] == pytest.approx(stats.norm.cdf(0.98) * 2 - 1, abs=0.05)
    assert cov.loc["narrow", "std_z"] == pytest.approx(2.0, rel=0.1)


def test_designs_are_expanded_in_the_client_deterministically():
    spec = study_from_mapping({"name": "random", "case": {"case": "parametric_cubic", "amplitude_g": 3.0},
                               "design": {"kind": "random", "points": 50, "seed": 4, "axes": {
                                   "gain": {"low": 1e-6, "high": 1e-3, "spacing": "log"},
                                   "right_strain_ue": {"low": -10.0, "high": 10.0},
                                   "case": {"values": ["parametric", "parametric_cubic"]}}},
                               "measures": ["steady_amplitude"]})
    a, b = expand_design(spec), expand_design(spec)
    pd.testing.assert_frame_equal(a, b)
    rng = np.random.default_rng(4)
    np.testing.assert_array_equal(a["gain"], np.exp(rng.uniform(math.log(1e-6), math.log(1e-3), size=50)))
    assert set(a["case"]) == {"parametric", "parametric_cubic"}


@pytest.mark.parametrize("change, key, accepted", [
    ({"measures": ["basins"]}, "measures", "attractor_class"),
    ({"colour": "red"}, "colour", "chunk_points"),
    ({"design": {"kind": "grid", "axes": {"wind_speed": {"values": [1]}}}}, "design.axes.wind_speed", "amplitude_g"),
    ({"design": {"kind": "grid", "axes": {"gain": {"low": 0.0, "high": 1.0}}}}, "design.axes.gain", "from, to"),
    ({"design": {"kind": "lattice", "axes": {"gain": {"values": [1]}}}}, "design.kind", "grid, random"),
    ({"simulation": {"step_s": -1.0}}, "simulation.step_s", "> 0"),
    ({"case": {"case": "parametric", "amplitude_g": 3.2, "frequency_hz": 17.0, "law": "ppf"}}, "case.law",
     "accepted fields"),
    ({"plants": {"default": {"scale": {"right.stiffness": 2.0}}}}, "plants.default.scale", "coupling_per_s2"),
    ({"measures": ["attractor_class", "identification_estimates"]}, "measures", "identification_estimates alone"),
])
def test_a_bad_study_file_gives_one_line_naming_the_key_and_the_accepted_values(tmp_path, capsys, change, key,
                                                                                accepted):
    import yaml

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({**BASIN, **change}))
    assert run_study_main([str(path), "--output-dir", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("run_study: error: ")
    assert key in err and accepted in err
    assert not (tmp_path / "out").exists()


def test_the_command_runs_a_study_file_and_prints_the_class_fractions(tmp_path, capsys, monkeypatch):
    import yaml
    from distributed import LocalCluster

    path = tmp_path / "basin.yaml"
    path.write_text(yaml.safe_dump({**BASIN, "name": "cli", "design": {"kind": "grid", "axes": {
        "right_strain_ue": {"values": [-5.0, 160.0]}, "left_strain_ue": {"values": [3.0, 80.0]}}}}))
    with LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster:
        assert run_study_main([str(path), "--output-dir", str(tmp_path), "--scheduler", cluster.scheduler_address,
                               "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "trivial" in out and "in phase" in out and "%" in out
    assert (tmp_path / "cli" / "basins.png").stat().st_size > 10_000
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert run_study_main([str(path), "--scheduler", "tcp://127.0.0.1:1", "--output-dir",
                               str(tmp_path / "x")]) == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err
