"""Identification of every plant parameter from the identification plan's runs (tail_identification.identification).

The round trip of issue 6: the plan's three experiments (each clamped tail's amplitude sweep and free decay, the
coupled sweep) on the simulated rig with noise, identified, against the parameters they ran with -- the
identified set of DESIGN.md and every parameter moved by 20 %; the identified file loaded into the plant
reproduces the measured response curve; the offline tool on bags, and its refusals of bad bags.
"""

import argparse
import dataclasses
import json
import math

import numpy as np
import pytest
import rclpy
from helpers.identification_bags import plan_bags, write_run_bag
from helpers.identification_rig import CASES, DEFAULT, plan_run, plan_runs
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tail_identification import main_job_identification
from tail_identification.graph import InProcessGraph
from tail_identification.identification import IdentificationRun, identify, reproduce_response, write_parameter_file
from tail_identification.identification_node import IdentificationNode
from tail_identification.identification_plan import PlanSettings, identification_plan
from tail_identification.identify_cli import main
from tail_identification.recorded_run import RecordedRun
from tail_plant_sim.config import ConfigError
from tail_plant_sim.excitation import AmplitudeSweepStep, ExcitationProgram, sine_program, write_program
from tail_plant_sim.parameters import load_plant_parameters
from tail_plant_sim.ros_io import BASE_ACCEL_TOPIC, IDENTIFICATION_RESULT_TOPIC, IDENTIFY_SERVICE, LATCHED_QOS
from tail_plant_sim.sensors import BridgeConfig
from tail_plant_sim.simulation import simulate

#: Acceptance of the issue: relative error per parameter kind.
TOLERANCE = {"natural_frequency_hz": 1e-3, "linear_damping_per_s": 0.1, "quadratic_damping_per_ue": 0.1,
             "cubic_stiffness_per_s2_ue2": 0.1, "parametric_gain_per_s2_g": 0.1, "coupling_per_s2": 0.15}


@pytest.fixture(scope="module", params=list(CASES), ids=list(CASES))
def identified(request):
    runs = plan_runs(request.param)
    return CASES[request.param], runs, identify(runs)


def _true(params, key):
    return params.coupling_per_s2 if key == "coupling_per_s2" else getattr(params.tail(key.split(".")[0]),
                                                                           key.split(".")[1])


def test_every_parameter_is_recovered_within_the_acceptance_and_its_interval(identified):
    params, _, ident = identified
    assert len(ident.estimates) == 11  # 5 per tail and k
    for key, estimate in ident.estimates.items():
        true = _true(params, key)
        assert abs(estimate.value / true - 1) < TOLERANCE[key.split(".")[-1]], (key, estimate, true)
        assert estimate.contains(true), (key, estimate, true)
        assert math.isclose(_true(ident.parameters, key), estimate.value)  # the file holds the estimates
    # The frequencies are the ODE's w_i (clamped W_i^2 = w_i^2 + k is what the free decays measure).
    for tail in ("right", "left"):
        assert ident.clamped[tail].decay.natural_frequency_hz.contains(params.clamped_frequency_hz(tail))
        assert abs(ident.clamped[tail].decay.natural_frequency_hz.value / params.tail(tail).natural_frequency_hz
                   - 1) > 0.01


def test_identified_file_loaded_into_the_plant_reproduces_the_measured_response_curve(identified, tmp_path):
    _, runs, ident = identified
    write_parameter_file(tmp_path / "identified.yaml", ident)
    loaded = load_plant_parameters(tmp_path / "identified.yaml")
    assert loaded == ident.parameters
    coupled = next(r for r in runs if r.kind == "coupled")
    comparison = reproduce_response(coupled, loaded)
    assert comparison.worst_relative_error < 0.05 and len(comparison.force_g) == 6
    assert np.all(comparison.measured_ue.max(axis=1) > 100.0)  # a nontrivial response curve
    # (the check can fail: the shipped defaults do not reproduce the perturbed tails' curve)
    if coupled.true_parameters != DEFAULT:
        assert reproduce_response(coupled, DEFAULT).worst_relative_error > 0.05


def test_clamped_only_methods_take_k_from_the_base_file(identified):
    params, runs, ident = identified
    clamped = [r for r in runs if r.kind != "coupled"]
    sweep_only = identify(clamped, "force_response", base=params)
    assert "coupling_per_s2" not in sweep_only.estimates
    assert sweep_only.parameters.coupling_per_s2 == params.coupling_per_s2
    for tail in ("right", "left"):
        w = sweep_only.estimates[f"{tail}.natural_frequency_hz"]
        assert w.contains(params.tail(tail).natural_frequency_hz)
    decay_only = identify(clamped, "free_decay", base=DEFAULT)
    assert set(decay_only.estimates) == {f"{t}.{n}" for t in ("right", "left") for n in
                                         ("natural_frequency_hz", "linear_damping_per_s", "quadratic_damping_per_ue")}
    assert decay_only.parameters.right.parametric_gain_per_s2_g == DEFAULT.right.parametric_gain_per_s2_g


# -- the offline tool on bags -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bags():
    return {kind: str(path) for kind, path in plan_bags("default").items()}


def _refused(capsys, args, output, match):
    output.write_text("keep")
    with pytest.raises(SystemExit) as code:
        main(args + ["--output", str(output)])
    err = capsys.readouterr().err.strip()
    assert code.value.code == 2 and len(err.splitlines()) == 1 and match in err, err
    assert output.read_text() == "keep"  # nothing overwritten


def test_offline_tool_identifies_from_bags_and_writes_the_file_the_plant_loads(bags, tmp_path, capsys):
    # The default round trip through bags: the file the tool writes, against the truth.
    paths = bags
    output = tmp_path / "identified.yaml"
    main(list(paths.values()) + ["--output", str(output), "--no-check-response"])  # (returns: exit code 0)
    out = capsys.readouterr().out
    loaded = load_plant_parameters(output)
    for key, tolerance in [(f"{t}.{n}", TOLERANCE[n]) for t in ("right", "left") for n in TOLERANCE
                           if n != "coupling_per_s2"] + [("coupling_per_s2", TOLERANCE["coupling_per_s2"])]:
        assert abs(_true(loaded, key) / _true(DEFAULT, key) - 1) < tolerance, key
    table = out.split("in interval", 1)[1].split("clamped frequencies", 1)[0]
    assert len(table.strip().splitlines()) == 11 and " NO" not in table and table.count(" yes") == 11


def test_offline_tool_refuses_bags_without_channels_with_lost_samples_or_too_short(bags, tmp_path, capsys):
    paths = bags
    coupled = plan_run("default", "coupled")
    short = np.arange(len(coupled.t_s)) < 2000
    write_run_bag(tmp_path / "no_accel", coupled, skip_topics=(BASE_ACCEL_TOPIC,), keep=short)
    write_run_bag(tmp_path / "lost", coupled, keep=short & ((np.arange(len(short)) < 700) |
                                                             (np.arange(len(short)) > 720)))
    write_run_bag(tmp_path / "cut", coupled, keep=short)
    out = tmp_path / "identified.yaml"
    clamped = [paths["clamped_right"], paths["clamped_left"]]
    _refused(capsys, [str(tmp_path / "no_accel")] + clamped, out, "topic /base/accel was not recorded")
    _refused(capsys, [str(tmp_path / "lost")] + clamped, out, "21 samples are missing")
    _refused(capsys, [str(tmp_path / "cut")] + clamped, out, "too short, the run was cut off")
    _refused(capsys, clamped, out, "method all needs the coupled run")
    _refused(capsys, clamped + [paths["clamped_left"]], out, "are both clamped_left runs")
    _refused(capsys, [paths["clamped_right"], paths["coupled"]], out, "needs the clamped_left run")


def test_clipped_strain_and_a_sweep_without_nontrivial_response_are_refused():
    clamped = [plan_run("default", "clamped_right"), plan_run("default", "clamped_left")]
    coupled = plan_run("default", "coupled")
    # A 1 V conditioner range (189 ue) under the left tail's ~500 ue response.
    narrow = dataclasses.replace(coupled.rig, strain_gage=BridgeConfig(full_scale_v=1.0))
    with pytest.raises(ConfigError, match="strain is clipped"):
        identify(clamped + [dataclasses.replace(coupled, rig=narrow)])
    # Both tails from rest below the trivial branch's threshold: they stay at rest.
    step = AmplitudeSweepStep(frequency_hz=18.0, start_g=0.5, stop_g=1.5, step_g=0.5, settle_s=3.0, measure_s=1.5,
                              direction="up")
    program = ExcitationProgram(output="shaker", steps=(step,))
    rest = dataclasses.replace(coupled.rig, initial_strain_ue=(0.0, 0.0), initial_velocity_ue_per_s=(0.0, 0.0))
    trivial = IdentificationRun.from_simulation("trivial", simulate(DEFAULT, rest, program, program.duration_s),
                                                program, rest, DEFAULT)
    with pytest.raises(ConfigError, match="trivial: the coupled sweep has no nontrivial response"):
        identify(clamped + [trivial])


def test_main_job_records_the_plan_with_zero_law_controllers_and_reports_true_beside_identified(
        tmp_path, capsys, monkeypatch):
    # The main job's identification part (main_job_identification) without the graph: its recordings are
    # replaced by the same experiments simulated (the recording is record_run's, the bag route the offline
    # tool's tests above); what is tested is what the job asks for and what it does with the result.
    recorded = []

    def record_run(bag_path, plant, generator, controllers, *, duration_s, **kwargs):
        kind = {"left": "clamped_right", "right": "clamped_left", "none": "coupled"}[plant["rig.clamped_tail"]]
        recorded.append((kind, dict(plant), controllers, duration_s, bag_path))
        return RecordedRun(bag_path, duration_s, 0.0, None, None, False)

    def identify_bags(paths, method="all", base=None):
        assert [str(p) for p in paths] == [str(r[4]) for r in recorded] and method == "all"
        runs = list(plan_runs("default"))
        return identify(runs, method, base), runs

    monkeypatch.setattr(main_job_identification, "record_run", record_run)
    monkeypatch.setattr(main_job_identification, "identify_bags", identify_bags)
    args = argparse.Namespace(seed=0, bag_dir=str(tmp_path / "bags"), processes=False, domain_id=None)
    part = main_job_identification.run_identification(args, tmp_path)
    plan = identification_plan(load_plant_parameters(), PlanSettings(seed=0))
    assert [(k, p, d) for k, p, _, d, _ in recorded] == [(e.name, e.rig, e.duration_s) for e in plan]
    assert all(c == {"right": {"law": "zero"}, "left": {"law": "zero"}} for _, _, c, _, _ in recorded)
    assert len(part["parameters"]) == 11 and all(row["in_interval"] for row in part["parameters"])
    assert all(abs(row["identified"] / row["true"] - 1) == pytest.approx(abs(row["relative_error"]))
               for row in part["parameters"])
    assert part["response_check"]["worst_relative_error"] < 0.05
    assert load_plant_parameters(part["parameter_file"]) == identify(plan_runs("default")).parameters
    json.dumps(part)  # (goes into summary.json)
    main_job_identification.print_identification(part)
    printed = capsys.readouterr().out
    assert "true" in printed and "identified" in printed and printed.count(" yes") == 11
    assert "reproduce the measured coupled response curve" in printed


# -- the identification node ------------------------------------------------------------------------------------
def test_node_collects_a_live_run_and_identifies_on_the_service_call_refusing_an_incomplete_set(
        ros_domain, tmp_path):

    program_file = tmp_path / "program.yaml"
    write_program(program_file, sine_program(2.0, 18.0, 1.0))
    rig = {"rig.sample_rate_hz": 500.0, "rig.clamped_tail": "left", "rig.initial_strain_ue": [20.0, 0.0]}
    output = tmp_path / "identified.yaml"
    node_params = {**rig, "output_file": str(output)}
    results = []

    def node(context):
        return IdentificationNode(context=context, parameter_overrides=[Parameter(k, value=v)
                                                                        for k, v in node_params.items()])

    def client(context):
        c = rclpy.create_node("identify_client", context=context)
        c.create_subscription(String, IDENTIFICATION_RESULT_TOPIC, lambda m: results.append(json.loads(m.data)),
                              LATCHED_QOS)
        return c

    with InProcessGraph({**rig, "wait_for_controllers": "none", "min_strain_subscribers": 1, "duration_s": 2.0},
                        {"program_file": str(program_file)}, {"right": None, "left": None}, extra=(node, client),
                        domain_id=ros_domain) as g:
        ident, caller = g.extra
        assert g.spin_until(lambda: "clamped_right" in ident.runs, timeout_s=60, stop_when_done=False)
        run = ident.runs["clamped_right"]
        assert len(run.t_s) == 500 and run.t_s[0] == 0.0  # every sample of the 1 s program, from the first
        assert abs(run.strain_ue[:, 1]).max() < 1.0 < 10.0 < abs(run.strain_ue[:, 0]).max()  # (left clamped: noise)
        service = caller.create_client(Trigger, IDENTIFY_SERVICE)
        assert g.spin_until(service.service_is_ready, timeout_s=10, stop_when_done=False)
        future = service.call_async(Trigger.Request())
        assert g.spin_until(lambda: future.done() and results, timeout_s=30, stop_when_done=False)
    assert not future.result().success and "method all needs the clamped_left and coupled run(s)" in \
        future.result().message
    assert results[-1] == {"ok": False, "error": future.result().message} and not output.exists()


def test_node_identifies_from_bags_writes_the_file_and_publishes_the_estimates(ros_domain, tmp_path):

    paths = plan_bags("default")
    output = tmp_path / "decays.yaml"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = IdentificationNode(context=context, parameter_overrides=[
            Parameter("bags", value=f"{paths['clamped_right']},{paths['clamped_left']}"),
            Parameter("method", value="free_decay"), Parameter("output_file", value=str(output))])
        try:
            result = node.identify()
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert result["ok"] and load_plant_parameters(output).right.linear_damping_per_s == \
        result["parameters"]["right.linear_damping_per_s"]["value"]
    for key, entry in result["parameters"].items():
        assert entry["low"] <= _true(DEFAULT, key) <= entry["high"], key
