"""The experiment runner: presets, the file schema and its refusals, a shortened sweep end to end, replayed."""

import csv
import json
import subprocess

import numpy as np
import pytest
import yaml
from rclpy.parameter import Parameter

from tail_analysis.sweep_summary import CSV_COLUMNS, step_responses
from tail_bags.player import BagPlayerNode
from tail_bags.reader import iter_messages, read_bag
from tail_bags.recorder import BagRecorderNode, spin_until_quiet
from tail_bags.testing import RosContext
from tail_bringup import experiment as ex
from tail_bringup.cli.run_experiment import main as run_experiment_main
from tail_common.config import flatten, to_mapping
from tail_common.parameters import TAILS, load_plant_parameters
from tail_common.testing import installed_executable
from tail_controllers.settings import default_settings, with_parameters


def _points(experiment):
    """(direction, frequency, amplitude) of every measured step, in program order."""
    return [(s.step.direction, s.frequency_hz, s.amplitude_g) for s in experiment.program.segments()
            if s.step is not None and s.step.stage == "measure"]


def _grid(start, stop, step):
    n = int(round((stop - start) / step))
    return [round(start + i * step, 10) for i in range(n + 1)]


@pytest.mark.parametrize("name, amplitude, start, stop", [
    ("ch2_frequency_sweep_3p2g", 3.2, 15.5, 18.5), ("ch2_frequency_sweep_2p75g", 2.75, 15.5, 18.5),
    ("ch3_frequency_sweep_3p1g_open_loop", 3.1, 16.0, 19.5), ("ch3_frequency_sweep_3p1g_closed_loop", 3.1, 16.0, 19.5)])
def test_parametric_frequency_sweep_presets_are_the_dissertations_up_and_down_in_0p1_hz(name, amplitude, start, stop):
    e = ex.load_experiment(name)
    up = _grid(start, stop, 0.1)
    assert [(d, f) for d, f, _ in _points(e)] == [("up", f) for f in up] + [("down", f) for f in up[::-1][1:]]
    assert {a for _, _, a in _points(e)} == {amplitude}
    assert e.program.output == "shaker" and e.ratio == 0.5
    assert sum(1 for ev in e.program.events if ev.kind == "pluck") == 2 * len(up) - 1
    assert e.duration_s == pytest.approx((2 * len(up) - 1) * 35.0)


def test_amplitude_and_primary_resonance_presets():
    e = ex.load_experiment("ch2_amplitude_sweep_18hz")
    up = _grid(2.5, 3.4, 0.1)
    assert _points(e) == [("up", 18.0, a) for a in up] + [("down", 18.0, a) for a in up[::-1][1:]]
    for level in ("0p33", "1p65", "3p3"):
        e = ex.load_experiment(f"ch5_primary_sweep_{level}g")
        assert e.program.output == "exciter" and e.ratio == 1.0
        assert {a for _, _, a in _points(e)} == {float(level.replace("p", "."))}
        freqs = [f for d, f, _ in _points(e) if d == "up"]
        assert freqs[0] == 8.0 and freqs[-1] == 10.0 and len(freqs) == 41


def test_every_preset_validates_and_its_controllers_take_their_parameters():
    plant = load_plant_parameters()
    assert len(ex.preset_names()) == 8
    for name in ex.preset_names():
        e = ex.load_experiment(name)
        for tail in TAILS:
            spec = e.controllers[tail]
            assert spec is not None, name
            runtime = {k: v for k, v in spec.parameters.items()
                       if k in flatten(to_mapping(default_settings(tail, plant)))}
            with_parameters(default_settings(tail, plant), runtime)  # the controller's own check
    # Chapter 3.6's closed loop: cubic feedback acting on both tails from the start of the sweep.
    closed = ex.load_experiment("ch3_frequency_sweep_3p1g_closed_loop")
    assert not [ev for ev in closed.program.events if ev.kind == "controller"]
    assert all(closed.controllers[t].parameters["law"] == "cubic_velocity"
               and closed.controllers[t].parameters["enabled"] is True for t in TAILS)


SMALL = {
    "experiment": {
        "name": "small",
        "controllers": {"right": {"law": "zero"}, "left": {"law": "zero"}},
        "excitation_program": {"output": "shaker", "steps": [
            {"kind": "sine", "amplitude_g": 3.0, "frequency_hz": 18.0, "duration_s": 1.0}]},
    }
}


def _variant(tmp_path, change):
    doc = yaml.safe_load(yaml.safe_dump(SMALL))
    change(doc["experiment"])
    path = tmp_path / "experiment.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _drop(key):
    return lambda e: e.pop(key)


BAD = [
    (lambda e: e.update(colour="red"), "unknown key experiment.colour"),
    (lambda e: e.update(schedule=[{"at_s": 0.5, "tail": "right", "when": 1}]), "experiment.schedule[0].when"),
    (lambda e: e.update(schedule=[{"at_s": 2.0, "tail": "both", "enabled": True}]), "impossible schedule"),
    (lambda e: (e["controllers"].update(left=None), e.update(schedule=[{"at_s": 0.5, "tail": "left",
                                                                        "enabled": True}])), "impossible schedule"),
    (lambda e: e.update(schedule=[{"at_s": 0.5, "tail": "right"}]), "changes nothing"),
    (lambda e: e["excitation_program"]["steps"][0].update(duration_s=0.0), "give experiment.duration_s"),
    (lambda e: e.update(plant={"rig.colour": 1}), "unknown plant parameter experiment.plant.rig.colour"),
    (lambda e: e.update(plant={"amplitud_g": 3}), "unknown plant parameter experiment.plant.amplitud_g"),
    # A controller section is checked as the controller checks it at start: a bad law or a misspelt name.
    (lambda e: e["controllers"].update(right={"law": "pid"}), "experiment.controllers.right: law = 'pid'"),
    (lambda e: e["controllers"].update(right={"cubic_velocity.gain": 1.0}),
     "unknown controller parameter cubic_velocity.gain; did you mean cubic_velocity.gain_s_per_ue2?"),
    (lambda e: e.update(plant={"rig.sample_rate_hz": -5.0}), "sample_rate_hz"),
    (lambda e: e["controllers"].update(right=None, left=None), "both are null"),
    (lambda e: e["excitation_program"]["steps"][0].update(kind="chirp"), "kind = 'chirp'"),
    (lambda e: e.update(plucks={"every_step": {"tail": "middle", "strain_ue": 5.0}}), "every_step.tail"),
    (_drop("name"), "experiment.name is missing"),
]


@pytest.mark.parametrize("change, needle", BAD)
def test_a_bad_experiment_file_is_refused_with_one_line_naming_it_and_nothing_is_written(change, needle, tmp_path,
                                                                                         capsys):
    path = _variant(tmp_path, change)
    with pytest.raises(SystemExit) as code:
        run_experiment_main([str(path), "--bag", str(tmp_path / "bag"), "--output-dir", str(tmp_path / "out")])
    assert code.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and str(path) in err
    assert not (tmp_path / "bag").exists() and not (tmp_path / "out").exists()


def test_an_existing_bag_or_summary_folder_a_bad_set_or_a_missing_file_is_refused(tmp_path):
    exe = str(installed_executable("tail_bringup", "run_experiment"))
    good = _variant(tmp_path, lambda e: None)
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "keep.txt").write_text("precious")
    (tmp_path / "out" / "small").mkdir(parents=True)
    cases = [
        ([str(good), "--bag", str(tmp_path / "bag"), "--output-dir", str(tmp_path / "elsewhere")], "exists already"),
        ([str(good), "--bag", str(tmp_path / "new"), "--output-dir", str(tmp_path / "out")], "exists already"),
        ([str(good), "--set", "excitation_program.steps.3.duration_s=1"], "not an index"),
        ([str(tmp_path / "missing.yaml")], "does not exist"),
    ]
    for args, needle in cases:
        proc = subprocess.run([exe, *args], capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and needle in proc.stderr, (args, proc.stderr)
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["keep.txt"]
    assert not (tmp_path / "new").exists() and not (tmp_path / "elsewhere").exists()
    assert list((tmp_path / "out" / "small").iterdir()) == []
    check = subprocess.run([exe, str(good), "--check"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert check.returncode == 0 and "1 steps, shaker output, 1 s of rig time" in check.stdout
    assert not (tmp_path / "bags").exists()


def test_a_shortened_sweep_gives_one_response_curve_live_from_its_bag_and_from_a_replay(ros_domain, tmp_path):
    sets = ("excitation_program.steps.0.start_hz=17.8", "excitation_program.steps.0.stop_hz=18.0",
            "excitation_program.steps.0.settle_s=0.5", "excitation_program.steps.0.measure_s=0.3",
            "plucks.every_step.strain_ue=20.0")
    e = ex.load_experiment("ch2_frequency_sweep_3p2g", sets)
    bag, out = tmp_path / "bag", tmp_path / "out"
    summary = ex.run(e, bag, out, domain_id=ros_domain, live=True)

    # The live run and its bag agree exactly, and the sweep found the resonance: a real curve.
    assert summary["live_equals_bag"] and summary["samples"] == summary["samples_expected"] == 8000
    rows = step_responses(*(lambda d: (d.t_s, d.strain_ue, d.segments))(read_bag(bag)), ratio=0.5)
    assert [r.excitation_frequency_hz for r in rows] == [17.8, 17.9, 18.0, 17.9, 17.8]
    assert [r.direction for r in rows] == ["up"] * 3 + ["down"] * 2
    assert max(r.left_amplitude_ue for r in rows) > 50.0
    with open(out / "summary.csv") as handle:
        table = list(csv.DictReader(handle))
    assert tuple(table[0]) == CSV_COLUMNS
    assert [float(r["left_amplitude_ue"]) for r in table] == [r.left_amplitude_ue for r in rows]
    assert json.loads((out / "summary.json").read_text())["steps"][2]["right_phase_deg"] == rows[2].right_phase_deg
    assert (out / "response_curve.png").stat().st_size > 10_000

    # The bag carries the experiment: the document as run, the program, every node's parameters.
    meta = read_bag(bag).metadata
    assert meta["experiment"]["experiment"]["name"] == "ch2_frequency_sweep_3p2g"
    assert meta["experiment"]["experiment"]["excitation_program"]["steps"][0]["settle_s"] == 0.5
    assert {"/plant_simulator", "/excitation_generator", "/right_tail/tail_controller",
            "/left_tail/tail_controller"} <= set(meta["nodes"])
    assert meta["nodes"]["/plant_simulator"]["source"] == "direct"

    # Replay the bag into a new one; the offline summary of the replay is the same curve.
    replay = tmp_path / "replay"
    ctx = RosContext(ros_domain)
    try:
        rec = ctx.add(BagRecorderNode(context=ctx.context,
                                      parameter_overrides=[Parameter("output", value=str(replay))]))
        player = ctx.add(BagPlayerNode(context=ctx.context, parameter_overrides=[
            Parameter("bag", value=str(bag)), Parameter("as_fast_as_possible", value=True),
            Parameter("wait_for_subscribers", value=1), Parameter("exit_when_done", value=False)]))
        ctx.spin_until(lambda: player.done)
        spin_until_quiet(ctx.executor, rec, 0.3, 10.0)
        rec.close()
    finally:
        ctx.close()
    again = read_bag(replay)
    assert np.array_equal(again.strain_ue, read_bag(bag).strain_ue)
    assert step_responses(again.t_s, again.strain_ue, again.segments, ratio=0.5) == rows
    assert len(list(iter_messages(replay, ["/right_tail/command"]))) == len(
        list(iter_messages(bag, ["/right_tail/command"])))


def test_a_schedule_switches_the_controller_on_at_its_time(ros_domain, tmp_path):
    def closed_loop(e):
        e["controllers"] = {t: {"law": "cubic_velocity", "enabled": False} for t in TAILS}
        e["schedule"] = [{"at_s": 0.5, "tail": "both", "enabled": True}]
        e["excitation_program"]["events"] = [{"kind": "pluck", "at_s": 0.01, "tail": "right", "strain_ue": 50.0}]

    e = ex.experiment_from_mapping(yaml.safe_load(_variant(tmp_path, closed_loop).read_text()))
    ex.run(e, tmp_path / "bag", tmp_path / "out", domain_id=ros_domain)
    data = read_bag(tmp_path / "bag")
    before = data.t_s < 0.5
    assert np.all(data.voltage_v[before] == 0.0)  # output off until the scheduled instant
    assert np.abs(data.voltage_v[data.t_s > 0.7]).max() > 0.0  # then the law drives the PZTs


def test_record_run_across_processes_records_the_whole_run_with_the_nodes_parameters(ros_domain, tmp_path):
    """What the main job calls: the graph in processes, the recorder started first, stopped cleanly."""
    from tail_bringup.graph_spec import GraphSpec
    from tail_bringup.recorded_run import Recording, record_run
    from tail_excitation.programs import load_program, sine_program, write_program
    from tail_model.rig import RigConfig
    from tail_model.simulation import simulate

    program = tmp_path / "program.yaml"
    write_program(program, sine_program(3.0, 18.0, 0.5))
    (tmp_path / "experiment.yaml").write_text(yaml.safe_dump({"note": "main job run"}))
    checks = []
    graph = GraphSpec.from_parameters({"rig.seed": 0}, {"program_file": str(program)},
                                      {t: {"law": "zero"} for t in TAILS})
    recording = Recording(tmp_path / "bag", 0.5, processes=True, collect=True,
                          experiment_file=str(tmp_path / "experiment.yaml"), log_dir=tmp_path / "logs", timeout_s=300)
    run = record_run(graph, recording, domain_id=ros_domain,
                     stop=lambda collector: checks.append(collector.latest_ns) and False)
    assert run.fault is None and not run.stopped_early and checks  # the live collector was handed to stop()
    data = read_bag(run.bag_path)
    assert data.info.complete and data.info.recording["dropped"] == 0
    ref = simulate(load_plant_parameters(), RigConfig(seed=0), load_program(program), 0.5)
    assert np.array_equal(data.t_ns, np.arange(1000) * 500_000) and np.array_equal(data.strain_ue, ref.strain_ue)
    assert np.array_equal(data.voltage_v, np.zeros((1000, 2)))
    meta = data.metadata
    assert meta["experiment"] == {"note": "main job run"}
    assert meta["nodes"]["/plant_simulator"]["source"] == "parameter_services"
    assert meta["nodes"]["/plant_simulator"]["parameters"]["duration_s"] == 0.5
    assert meta["nodes"]["/right_tail/tail_controller"]["parameters"]["law"] == "zero"
    assert meta["excitation_program"]["steps"][0]["frequency_hz"] == 18.0 and meta["seed"]["rig.seed"] == 0
