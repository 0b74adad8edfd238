"""The main job's neural mode through the node graph: the neurocontroller beside cubic velocity feedback."""

import json

import pytest

from tail_bringup.cli.main_job import main
from tail_bringup.neural_comparison import print_neural_comparison
from tail_common.parameters import TAILS


def test_main_job_neural_mode_runs_the_neurocontroller_beside_cubic_feedback_through_the_graph(tmp_path, ros_domain,
                                                                                               capsys):
    out = tmp_path / "job"
    # Shortened: 3 s of rig time per run (the open-loop response has grown to tens of ue by then).
    with capsys.disabled(), pytest.raises(SystemExit) as code:  # (rclpy's executor needs the real stderr)
        main(["--neural", "--output-dir", str(out), "--bag-dir", str(tmp_path / "bags"), "--domain-id",
              str(ros_domain), "--min-duration-s", "3"])
    assert code.value.code == 0
    summary = json.loads((out / "neural_comparison.json").read_text())
    runs = summary["runs"]
    assert set(runs) == {"open_loop", "cubic_velocity", "neural"} and summary["sample_rate_hz"] == 1000.0
    for tail in TAILS:
        assert runs["open_loop"]["steady_amplitude_ue"][tail] > 10.0
        assert runs["open_loop"]["peak_voltage_v"][tail] == 0.0
        for law in ("cubic_velocity", "neural"):
            assert runs[law]["steady_amplitude_ue"][tail] < 0.2 * runs["open_loop"]["steady_amplitude_ue"][tail]
            assert runs[law]["peak_voltage_v"][tail] > 1.0  # the law acted through the graph
    print_neural_comparison(summary, str(out))
    assert "neural" in capsys.readouterr().out
