"""The main job's closed-loop extension: open loop, then cubic velocity feedback, both reported and plotted."""

import json

import numpy as np
import pytest

from tail_bringup.cli.main_job import main, print_summary


def test_main_job_runs_open_then_closed_loop_and_reports_reduction_voltage_and_power(tmp_path, ros_domain, capsys):
    out = tmp_path / "job"
    # Shortened: 3 s of rig time per run (the open-loop response has grown past 100 ue by then).
    with capsys.disabled(), pytest.raises(SystemExit) as code:  # (rclpy's executor needs the real stderr)
        main(["--output-dir", str(out), "--domain-id", str(ros_domain), "--min-duration-s", "3",
              "--max-duration-s", "3", "--skip-identification"])
    assert code.value.code == 0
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
