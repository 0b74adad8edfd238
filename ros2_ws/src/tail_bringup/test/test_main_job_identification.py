"""The main job's identification part and the identification node, through the bring-up."""

import json

import pytest
import rclpy
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from tail_bringup import main_job_identification
from tail_bringup.graph import InProcessGraph
from tail_bringup.graph_spec import ControllerSpec, GraphSpec, PlantSpec
from tail_bringup.main_job import MainJobSpec
from tail_bringup.recorded_run import RecordedRun
from tail_common.parameters import TAILS, load_plant_parameters
from tail_common.ros.qos import LATCHED_QOS
from tail_common.topics import IDENTIFICATION_RESULT_TOPIC, IDENTIFY_SERVICE
from tail_excitation.generator_settings import GeneratorSettings
from tail_excitation.programs import sine_program, write_program
from tail_identification.identification_node import IdentificationNode
from tail_identification.pipeline import identify
from tail_identification.plan import PlanSettings, identification_plan
from tail_identification.testing import plan_runs


def test_main_job_records_the_plan_open_loop_with_no_controller_and_reports_true_beside_identified(
        tmp_path, capsys, monkeypatch):
    # The main job's identification part (main_job_identification) without the graph: its recordings are
    # replaced by the same experiments simulated (the recording is record_run's, the bag route the offline
    # tool's tests); what is tested is what the job asks for and what it does with the result.
    recorded = []

    def record_run(graph, recording, **kwargs):
        kind = {"left": "clamped_right", "right": "clamped_left", "none": "coupled"}[graph.plant.rig.clamped_tail]
        recorded.append((kind, graph, recording))
        return RecordedRun(recording.bag_path, recording.duration_s, 0.0, None, None, False)

    def identify_bags(paths, method="all", base=None):
        assert [str(p) for p in paths] == [str(r[2].bag_path) for r in recorded] and method == "all"
        runs = list(plan_runs("default"))
        return identify(runs, method, base), runs

    monkeypatch.setattr(main_job_identification, "record_run", record_run)
    monkeypatch.setattr(main_job_identification, "identify_bags", identify_bags)
    part = main_job_identification.run_identification(MainJobSpec(seed=0, bag_dir=str(tmp_path / "bags")), tmp_path)
    plan = identification_plan(load_plant_parameters(), PlanSettings(seed=0))
    assert [(k, g.plant, r.duration_s) for k, g, r in recorded] == [
        (e.name, PlantSpec.from_parameters({**e.rig, "wait_for_controllers": "none"}), e.duration_s) for e in plan]
    # Open loop with no controller in the loop (no round trip per sample): the recorder paces the plant.
    assert all(g.controllers == {t: None for t in TAILS} for _, g, _ in recorded)
    assert all(r.recorder_settings().acknowledge_samples for _, _, r in recorded)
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


def test_identification_runs_controllers_take_the_plans_rate_from_the_rig_and_see_no_irregular_interval(
        ros_domain, tmp_path):
    # The plan runs the rig at 500 Hz while the controllers are given only their law: they must take the
    # rate from the rig description (the single owner), not their shipped default, and so see every
    # sample interval as one period.
    experiment = identification_plan(load_plant_parameters(), PlanSettings(seed=0))[0]
    assert experiment.rig["rig.sample_rate_hz"] == 500.0
    program_file = tmp_path / "program.yaml"
    write_program(program_file, experiment.program)
    graph = GraphSpec(PlantSpec.from_parameters({**experiment.rig, "duration_s": 1.0}),
                      GeneratorSettings(program_file=str(program_file)),
                      {t: ControllerSpec({"law": "zero"}) for t in TAILS})
    with InProcessGraph(graph, domain_id=ros_domain) as g:
        assert g.spin_until(lambda: g.plant.done, timeout_s=120)
        cores = {t: node.core for t, node in g.controllers.items()}
    assert g.plant.rig.k == 500
    for tail, core in cores.items():
        assert core.sample_rate_hz == 500.0 and core.period_ns == 2_000_000, tail
        assert core.samples >= 499 and core.irregular_intervals == 0, (tail, core.samples, core.irregular_intervals)


# -- the identification node ------------------------------------------------------------------------------------
def test_node_collects_a_live_run_and_identifies_on_the_service_call_refusing_an_incomplete_set(
        ros_domain, tmp_path):

    program_file = tmp_path / "program.yaml"
    write_program(program_file, sine_program(2.0, 18.0, 1.0))
    rig = {"rig.sample_rate_hz": 500.0, "rig.clamped_tail": "left", "rig.initial_strain_ue": [20.0, 0.0]}
    output = tmp_path / "identified.yaml"
    results = []

    def node(context):
        return IdentificationNode(context=context, parameter_overrides=[Parameter("output_file", value=str(output))])

    def client(context):
        c = rclpy.create_node("identify_client", context=context)
        c.create_subscription(String, IDENTIFICATION_RESULT_TOPIC, lambda m: results.append(json.loads(m.data)),
                              LATCHED_QOS)
        return c

    graph = GraphSpec.from_parameters({**rig, "wait_for_controllers": "none", "min_strain_subscribers": 1,
                                       "duration_s": 2.0}, {"program_file": str(program_file)},
                                      {"right": None, "left": None})
    with InProcessGraph(graph, extra=(node, client), domain_id=ros_domain) as g:
        ident, caller = g.extra
        assert g.spin_until(lambda: "clamped_right" in ident.runs, timeout_s=60, stop_when_done=False)
        run = ident.runs["clamped_right"]
        assert run.rig == g.plant.description  # the rig's own description: 500 Hz, left clamped
        assert len(run.t_s) == 500 and run.t_s[0] == 0.0  # every sample of the 1 s program, from the first
        assert abs(run.strain_ue[:, 1]).max() < 1.0 < 10.0 < abs(run.strain_ue[:, 0]).max()  # (left clamped: noise)
        service = caller.create_client(Trigger, IDENTIFY_SERVICE)
        assert g.spin_until(service.service_is_ready, timeout_s=10, stop_when_done=False)
        future = service.call_async(Trigger.Request())
        assert g.spin_until(lambda: future.done() and results, timeout_s=30, stop_when_done=False)
    assert not future.result().success and "method all needs the clamped_left and coupled run(s)" in \
        future.result().message
    assert results[-1] == {"ok": False, "error": future.result().message} and not output.exists()
