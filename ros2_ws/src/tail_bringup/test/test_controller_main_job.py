"""The main job's closed-loop extension: open loop, then cubic velocity feedback, both reported and plotted."""

import json
import subprocess

import numpy as np
import pytest

from tail_bringup.cli.main_job import print_summary
from tail_common.testing import installed_executable


def test_main_job_runs_open_then_closed_loop_and_reports_reduction_voltage_and_power(tmp_path, ros_env, capsys):
    out = tmp_path / "job"
    # Shortened: 3 s of rig time per run (the open-loop response has grown past 100 ue by then). The installed
    # command, its output piped as a lab's log file or CI would take it.
    job = subprocess.run([str(installed_executable("tail_bringup", "main_job")), "--output-dir", str(out),
                          "--bag-dir", str(tmp_path / "bags"), "--min-duration-s", "3", "--max-duration-s", "3",
                          "--skip-identification"], env=ros_env, capture_output=True, text=True, timeout=900)
    assert job.returncode == 0, job.stderr
    # What a newcomer sees on a run that went well: where each run's logs went, its progress, the results --
    # no node's log line, and no warning.
    assert "WARN" not in job.stdout + job.stderr and "ERROR" not in job.stdout + job.stderr, job.stdout + job.stderr
    assert f"open loop: node logs in {out / 'logs'}/" in job.stdout
    assert f"cubic feedback: node logs in {out / 'logs_closed_loop'}/" in job.stdout
    assert "[INFO]" not in job.stdout + job.stderr
    progress = [line.split("]")[0].count("#") for line in job.stdout.splitlines() if line.startswith("  open loop [")]
    assert len(progress) >= 5 and progress == sorted(progress) and progress[-1] >= 21  # a line per tenth, to the end
    assert "[plant_simulator]: lockstep at 2000 Hz" in (out / "logs" / "nodes.log").read_text()  # the log, in the file
    summary = json.loads((out / "summary.json").read_text())
    closed = summary["closed_loop"]
    for name in ("strain.csv", "strain.npz", "strain.png", "excitation_program.yaml", "closed_loop_strain.csv",
                 "closed_loop_strain.npz", "comparison.png"):
        assert (out / name).is_file(), name
    assert (out / "strain.csv").read_text().splitlines()[0] == "t_s,right_strain_ue,left_strain_ue,base_accel_g"
    data = np.load(out / "closed_loop_strain.npz")
    assert len(data["voltage_v"]) > 5990 and not np.isnan(data["voltage_v"]).any()  # (commands in flight dropped)
    for tail in ("right", "left"):
        assert closed["steady_amplitude_ue"][tail] < 0.2 * summary["steady_amplitude_ue"][tail]
        reduction = 100 * (1 - closed["steady_amplitude_ue"][tail] / summary["steady_amplitude_ue"][tail])
        assert closed["reduction_percent"][tail] == pytest.approx(reduction)
        assert closed["peak_voltage_v"][tail] == pytest.approx(np.abs(data["voltage_v"][:, 0 if tail == "right"
                                                                                        else 1]).max())
        assert 0.0 < closed["mean_power_w"][tail] < 1.0
    assert closed["cubic_gain_s_per_ue2"] == 1e-4 and closed["law"] == "cubic_velocity"
    print_summary(summary, str(out))
    printed = capsys.readouterr().out
    assert "cubic velocity feedback on both tails" in printed and "reduction: right" in printed
    assert "mean power" in printed and "peak voltage" in printed
