"""The main job through the rig bridge (``--rig emulator``): its identification part and its console account.

The recordings are replaced (as in test_main_job_identification) by the plan's experiments simulated and
stripped of what a bridge's bag lacks (the simulator's model and rig in the metadata): what is tested is
what the job asks of the bring-up per experiment, what it makes of bridge bags, how it reports a refused
bag and the bridge's real-time account. The recording through the bridge itself is
test_bridge_identification's; the whole run is the main job's (README "Rig bridge").
"""

import dataclasses
import json

import pytest

from tail_bringup import main_job_identification
from tail_bringup.cli.main_job import print_summary
from tail_bringup.main_job import MainJobSpec
from tail_bringup.recorded_run import RecordedRun
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, load_plant_parameters
from tail_identification.pipeline import identify
from tail_identification.plan import PlanSettings, identification_plan
from tail_identification.testing import experiment_rig, plan_runs
from tail_rig_bridge.calibration import load_calibration
from tail_rig_bridge.emulated_target import TargetConfig, rig_config_of

BRIDGE = {"samples": "70000", "lost_samples": "0", "duplicate_samples": "0", "reordered_samples": "0",
          "recorder_missing": "", "rt_samples": "0", "state": "done", "armed": "false"}


def _fake(monkeypatch, identify_bags):
    recorded = []

    def record_run(graph, recording, **kwargs):
        recorded.append(graph)
        return RecordedRun(recording.bag_path, recording.duration_s, 0.0, None, None, False, bridge=dict(BRIDGE))

    monkeypatch.setattr(main_job_identification, "record_run", record_run)
    monkeypatch.setattr(main_job_identification, "identify_bags", identify_bags)
    return recorded


def test_through_the_bridge_each_experiment_runs_on_its_own_rig_and_is_reported_against_the_targets_model(
        tmp_path, monkeypatch, capsys):
    def identify_bags(paths, method="all", base=None):  # (bridge bags: no model, no simulator rig recorded)
        runs = [dataclasses.replace(r, true_parameters=None, simulated_rig=None) for r in plan_runs("default")]
        return identify(runs, method, base), runs

    recorded = _fake(monkeypatch, identify_bags)
    spec = MainJobSpec(rig="emulator", bag_dir=str(tmp_path / "bags"))
    assert spec.processes and not spec.skip_identification
    part = main_job_identification.run_identification(spec, tmp_path)
    plan = identification_plan(load_plant_parameters(), PlanSettings(seed=0))
    assert [g.rig for g in recorded] == ["emulator"] * 3
    for graph, experiment in zip(recorded, plan):
        calibration = load_calibration(graph.bridge["calibration_file"])
        options = {k: v for k, v in graph.target.items() if not k.startswith("net_")}
        assert rig_config_of(calibration, TargetConfig(**options)) == experiment_rig(experiment)
        assert graph.controllers == {t: None for t in TAILS}
    # The true column is the emulated target's model; the coupled sweep re-simulated on its experiment's rig.
    assert len(part["parameters"]) == 11 and all(row["in_interval"] for row in part["parameters"])
    assert all(row["true"] is not None for row in part["parameters"])
    assert part["response_check"]["worst_relative_error"] < 0.05
    assert set(part["realtime"]) == {e.name for e in plan} and part["realtime"]["coupled"]["lost_samples"] == 0
    json.dumps(part)
    main_job_identification.print_identification(part)
    printed = capsys.readouterr().out
    assert printed.count("0 lost between target and bridge") == 3 and printed.count(" yes") == 11


def test_a_bridge_bag_with_a_gap_is_reported_in_one_line_instead_of_a_table(tmp_path, monkeypatch, capsys):
    why = "bag x: 3 samples are missing inside the record in 1 gap(s), the first at t = 1.002 s (3 sample(s) ..."

    def identify_bags(paths, method="all", base=None):
        raise ConfigError(why)

    _fake(monkeypatch, identify_bags)
    part = main_job_identification.run_identification(MainJobSpec(rig="emulator", bag_dir=str(tmp_path / "b")),
                                                      tmp_path)
    assert part["error"] == why and "parameters" not in part
    assert set(part["refused"]) == set(part["bags"])  # (each bag is tried on its own: here none was written)
    main_job_identification.print_identification(part)
    assert f"not identified: {why}" in capsys.readouterr().out
    with pytest.raises(ConfigError, match="3 samples are missing"):  # (lockstep: a gap is a defect, raised)
        main_job_identification.run_identification(MainJobSpec(bag_dir=str(tmp_path / "c")), tmp_path)


def test_the_console_summary_prints_the_bridges_realtime_account(capsys):
    account = {"samples": 60000, "lost_samples": 12, "duplicate_samples": 0, "reordered_samples": 1,
               "target_late_samples": 30, "rt_samples": 59988, "rt_late_right": 7, "rt_late_left": 9,
               "rt_latency_p50_us": 800.0, "rt_latency_p99_us": 61000.0, "rt_latency_max_us": 90000.0,
               "recorder_missing": "/right_tail/strain (59000 of 60000 messages)"}
    summary = {"steady_amplitude_ue": {"right": 152.9, "left": 462.3}, "base_accel_amplitude_g": 3.0,
               "excitation_frequency_hz": 18.0, "mode": "processes", "samples": 60000, "rig_time_s": 30.0,
               "wall_time_s": 31.0, "real_time_factor": 0.97, "settled": True, "response_frequency_hz": 9.0,
               "phase_relation": "in phase", "phase_left_minus_right_deg": 3.0, "fault": None, "realtime": account}
    print_summary(summary, "out")
    out = capsys.readouterr().out
    assert "60000 samples published, 12 lost between target and bridge (0 duplicates, 1 reordered dropped)" in out
    assert "late commands: right 7, left 9 of 59988 samples (the target held 30)" in out
    assert "p50 0.80 ms, p99 61.00 ms, max 90.00 ms" in out
    assert "recorder missed: /right_tail/strain (59000 of 60000 messages)" in out


@pytest.mark.parametrize("rig", ["sim", "emulator"])
def test_the_main_jobs_sample_rate_reaches_the_plant_or_the_bridges_calibration_and_the_target(
        tmp_path, monkeypatch, rig):
    from tail_bringup import main_job

    graphs = []

    def record_run(graph, recording, **kwargs):
        graphs.append(graph)
        raise KeyboardInterrupt  # (what is checked is the graph the run was given)

    monkeypatch.setattr(main_job, "record_run", record_run)
    spec = MainJobSpec(rig=rig, sample_rate_hz=1000.0, output_dir=str(tmp_path / "out"), bag_dir=str(tmp_path / "b"))
    with pytest.raises(KeyboardInterrupt):
        main_job.run_main_job(spec)
    (graph,) = graphs
    assert graph.rig == rig and graph.plant.rig.sample_rate_hz == 1000.0
    if rig == "emulator":  # (the bridge and the target read the derived calibration: the target's clock)
        assert load_calibration(graph.bridge["calibration_file"]).sample_rate_hz == 1000.0
    assert MainJobSpec().sample_rate_hz == 2000.0  # (the dissertation's rig, section 5.5)
    with pytest.raises(ConfigError, match="sample_rate_hz"):
        MainJobSpec(sample_rate_hz=50.0)


def test_a_closed_loop_that_did_not_keep_up_is_marked_not_valid_printed_and_exits_3(tmp_path, monkeypatch, capsys):
    from tail_bringup.cli import main_job as command
    from tail_bringup.realtime_report import MAX_LATE_FRACTION, closed_loop_verdict

    kept_up = {"rt_samples": 30000, "rt_missed_samples": 299, "rt_missed_fraction": 299 / 30000}  # (1 kHz cubic)
    behind = {"rt_samples": 54167, "rt_missed_samples": 50956, "rt_missed_fraction": 50956 / 54167}  # (2 kHz)
    assert closed_loop_verdict(kept_up, 1000.0) is None
    why = closed_loop_verdict(behind, 2000.0)
    assert why.startswith("not a closed-loop result: 94.1 % of the samples had a late command") and "2000 Hz" in why
    edge = {"rt_samples": 1000, "rt_missed_samples": round(1000 * MAX_LATE_FRACTION),
            "rt_missed_fraction": round(1000 * MAX_LATE_FRACTION) / 1000}
    assert closed_loop_verdict(edge, 2000.0) is None
    assert closed_loop_verdict({**edge, "rt_missed_samples": 51, "rt_missed_fraction": 51 / 1000}, 2e3)
    assert "unknown" in closed_loop_verdict({"rt_samples": 0, "rt_missed_fraction": 0.0}, 2000.0)  # (empty)
    assert "unknown" in closed_loop_verdict({}, 2000.0)  # (no account is no proof)
    assert "never armed" in closed_loop_verdict({**kept_up, "arms": 0}, 1000.0)
    assert closed_loop_verdict({**kept_up, "arms": 1}, 1000.0) is None
    summary = {"steady_amplitude_ue": {"right": 152.9, "left": 462.3}, "base_accel_amplitude_g": 3.0,
               "excitation_frequency_hz": 18.0, "mode": "processes", "samples": 60000, "rig_time_s": 30.0,
               "wall_time_s": 31.0, "real_time_factor": 0.97, "settled": True, "response_frequency_hz": 9.0,
               "phase_relation": "in phase", "phase_left_minus_right_deg": 3.0, "fault": None,
               "closed_loop": {"steady_amplitude_ue": {"right": 152.6, "left": 461.2}, "cubic_gain_s_per_ue2": 1e-4,
                               "samples": 60000, "rig_time_s": 30.0, "wall_time_s": 31.0, "settled": True,
                               "reduction_percent": {"right": 0.1, "left": 0.2},
                               "peak_voltage_v": {"right": 200.0, "left": 200.0},
                               "mean_power_w": {"right": 2.0, "left": 0.2}, "realtime_invalid": why}}
    monkeypatch.setattr(command, "run_main_job", lambda spec: summary)
    with pytest.raises(SystemExit) as exit_:
        command.main(["--rig", "emulator", "--output-dir", str(tmp_path / "o"), "--bag-dir", str(tmp_path / "b")])
    assert exit_.value.code == 3
    captured = capsys.readouterr()
    assert f"  NOT VALID: {why}" in captured.out and captured.err.strip().endswith(why)
