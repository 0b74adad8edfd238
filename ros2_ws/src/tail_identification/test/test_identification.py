"""Identification of every plant parameter from the identification plan's runs (tail_identification.pipeline).

The identification round trip: the plan's three experiments (each clamped tail's amplitude sweep and free decay, the
coupled sweep) on the simulated rig with noise, identified, against the parameters they ran with -- the
identified set of docs/model.md and every parameter moved by 20 %; the identified file loaded into the plant
reproduces the measured response curve; the offline tool on bags, and its refusals of bad bags.
"""

import dataclasses
import math

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from tail_common.acquisition import BridgeConfig
from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_common.topics import BASE_ACCEL_TOPIC
from tail_excitation.programs import AmplitudeSweepStep, ExcitationProgram
from tail_identification.cli.identify_parameters import main
from tail_identification.identification_node import IdentificationNode
from tail_identification.pipeline import IdentificationRun, identify, reproduce_response, write_parameter_file
from tail_identification.testing import CASES, DEFAULT, plan_bags, plan_run, plan_runs, write_run_bag
from tail_model.simulation import simulate

#: Acceptance: relative error per parameter kind.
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
    narrow = dataclasses.replace(coupled.rig, strain_full_scale_ue=BridgeConfig(full_scale_v=1.0).ue_per_volt)
    with pytest.raises(ConfigError, match="strain is clipped"):
        identify(clamped + [dataclasses.replace(coupled, rig=narrow)])
    # Both tails from rest below the trivial branch's threshold: they stay at rest.
    step = AmplitudeSweepStep(frequency_hz=18.0, start_g=0.5, stop_g=1.5, step_g=0.5, settle_s=3.0, measure_s=1.5,
                              direction="up")
    program = ExcitationProgram(output="shaker", steps=(step,))
    rest = dataclasses.replace(coupled.simulated_rig, initial_strain_ue=(0.0, 0.0),
                               initial_velocity_ue_per_s=(0.0, 0.0))
    trivial = IdentificationRun.from_record("trivial", simulate(DEFAULT, rest, program, program.duration_s),
                                            program, coupled.rig, DEFAULT, rest)
    with pytest.raises(ConfigError, match="trivial: the coupled sweep has no nontrivial response"):
        identify(clamped + [trivial])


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
