"""What a long command prints while a run goes: progress lines with an ETA, the nodes' log in a file."""

import io
import os

from tail_bringup.run_output import OWN_LOG, ProgressReport, watched_run


def test_progress_off_a_terminal_is_one_flushed_line_per_tenth_with_elapsed_time_and_eta():
    wall = [0.0]
    stream = io.StringIO()
    report = ProgressReport("open loop", 20.0, stream, tty=False, clock=lambda: wall[0])
    for k in range(41):  # 0.5 s of rig time every 3 s of wall time: 6 s wall per rig second
        wall[0] = 3.0 * k
        report(0.5 * k)
    report.finish()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 11  # 0 %, 10 %, ..., 100 %: one each
    assert lines[5] == "  open loop [############............]   10.0 of 20 s rig time, 1:00 wall ETA 1:00"
    assert lines[9].endswith("18.0 of 20 s rig time, 1:48 wall ETA 12 s")
    assert lines[10] == "  open loop [########################]   20.0 of 20 s rig time, 2:00 wall"


def test_progress_on_a_terminal_redraws_one_line_and_ends_it():
    stream = io.StringIO()
    report = ProgressReport("clamped right", 10.0, stream, tty=True, clock=lambda: 5.0, at_most=True)
    report(2.5)
    report(5.0)
    report.finish()
    text = stream.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and text.count("\n") == 1
    assert "5.0 of at most 10 s rig time" in text


def test_a_run_logs_into_its_folder_and_repeats_only_the_problems(tmp_path):
    out, problems = io.StringIO(), io.StringIO()
    with watched_run("cubic feedback", tmp_path / "logs", 3.0, out, problems) as progress:
        os.write(2, b"[INFO] [1.0] [plant_simulator]: lockstep at 2000 Hz\n")  # what rcutils writes, on fd 2
        os.write(2, b"[WARN] [2.0] [right_tail.tail_controller]: no strain for 1 s\n")
        (tmp_path / "logs" / "left_controller.log").write_text("[ERROR] [3.0] [left]: refused\n")  # a process's log
        progress(3.0)
    assert out.getvalue().splitlines()[0] == f"cubic feedback: node logs in {tmp_path / 'logs'}/"
    own = (tmp_path / "logs" / OWN_LOG).read_text()
    assert "[INFO] [1.0] [plant_simulator]" in own and "no strain" in own
    assert problems.getvalue().splitlines() == [
        "  left_controller.log: [ERROR] [3.0] [left]: refused",
        f"  {OWN_LOG}: [WARN] [2.0] [right_tail.tail_controller]: no strain for 1 s"]
    problems = io.StringIO()
    with watched_run("again", tmp_path / "logs", 1.0, io.StringIO(), problems):
        pass
    assert problems.getvalue() == ""  # a log folder's earlier lines are not this run's problems
