"""Parameter services (issue 12): rig facts read-only after start, every change logged with the caller's name."""

import time

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from tail_bags.reader import json_documents
from tail_bags.recorder import BagRecorderNode
from tail_common.access_policy import RUN_TIME_WRITABLE, is_writable
from tail_common.ros.node_main import make_executor
from tail_common.topics import AUDIT_SCHEMA, AUDIT_TOPIC
from tail_controllers.controller_node import TailControllerNode
from tail_plant_sim.plant_node import PlantSimulatorNode


def _spin_until(executor, condition, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s  # (a bound on a hang, not a measurement)
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        executor.spin_once(timeout_sec=0.02)


@pytest.fixture
def graph(ros_domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    nodes = []
    executor = make_executor(context)

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    yield context, executor, add
    executor.shutdown()
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown(context=context)


def _set(executor, client, params):
    _spin_until(executor, lambda: client.wait_for_services(timeout_sec=0.0))
    future = client.set_parameters(params)
    _spin_until(executor, future.done)
    return future.result().results


def test_a_parameter_change_is_logged_with_the_callers_node_name_and_rig_facts_are_refused(graph):
    context, executor, add = graph
    controller = add(TailControllerNode(context=context, namespace="/right_tail"))
    # The policy's run-time-writable set is exactly what the controller declares changeable (its laws and
    # gains), less use_sim_time: the two cannot drift apart.
    declared = {n for n in controller._parameters if not controller.describe_parameter(n).read_only}
    allowed = {n for n in controller._parameters if is_writable("tail_controller", n)}
    assert allowed == declared - {"use_sim_time"} and len(allowed) == 40
    operator = add(Node("rig_operator", context=context, namespace="/lab"))
    client = AsyncParameterClient(operator, "/right_tail/tail_controller")
    results = _set(executor, client, [Parameter("law", value="ppf"), Parameter("use_sim_time", value=False),
                                      Parameter("safety.voltage_limit_v", value=1000.0)])
    assert [r.successful for r in results] == [True, False, False]
    assert "use_sim_time is read-only while /right_tail/tail_controller runs" in results[1].reason
    assert controller.get_parameter("law").value == "ppf"
    assert controller.get_parameter("safety.voltage_limit_v").value == 200.0
    audit = controller.parameter_audit
    _spin_until(executor, lambda: audit.entries)
    line = audit.entries[-1]
    assert line.startswith("set_parameters from /lab/rig_operator: law = 'ppf', use_sim_time = False, "
                           "safety.voltage_limit_v = 1000.0 -> law -> set; use_sim_time -> refused (")
    assert "safety.voltage_limit_v -> refused (" in line
    # A second caller is told apart from the first.
    other = add(Node("tuning_script", context=context))
    _set(executor, AsyncParameterClient(other, "/right_tail/tail_controller"), [Parameter("ppf.gain", value=0.2)])
    _spin_until(executor, lambda: len(audit.entries) >= 2)
    assert audit.entries[-1] == "set_parameters from /tuning_script: ppf.gain = 0.2 -> ppf.gain -> set"


def test_the_plant_has_no_run_time_writable_parameter(graph):
    context, executor, add = graph
    plant = add(PlantSimulatorNode(context=context))
    operator = add(Node("rig_operator", context=context))
    client = AsyncParameterClient(operator, "/plant_simulator")
    names = ["rig.sample_rate_hz", "model.right.natural_frequency_hz", "session_id", "use_sim_time"]
    before = [plant.get_parameter(n).value for n in names]
    results = _set(executor, client, [Parameter(n, value=v) for n, v in zip(names, before)])
    assert not any(r.successful for r in results)  # (even the value it has: nothing may be set)
    assert "plant_simulator" not in RUN_TIME_WRITABLE and not is_writable("plant_simulator", "use_sim_time")
    _spin_until(executor, lambda: plant.parameter_audit.entries)
    assert plant.parameter_audit.entries[-1].startswith("set_parameters from /rig_operator: rig.sample_rate_hz = ")


def test_the_bag_holds_who_changed_what_and_when(graph, tmp_path):
    context, executor, add = graph
    controller = add(TailControllerNode(context=context, namespace="/right_tail"))
    recorder = add(BagRecorderNode(context=context,
                                   parameter_overrides=[Parameter("output", value=str(tmp_path / "b"))]))
    operator = add(Node("rig_operator", context=context, namespace="/lab"))
    publisher = controller.parameter_audit._publisher
    _spin_until(executor, lambda: publisher.get_subscription_count() >= 1)  # (the recorder records the audit log)
    _set(executor, AsyncParameterClient(operator, "/right_tail/tail_controller"),
         [Parameter("law", value="cubic_velocity"), Parameter("rig.sample_rate_hz", value=1.0)])
    _spin_until(executor, lambda: recorder._counts.get(AUDIT_TOPIC, 0) >= 1)
    before_ns = controller.get_clock().now().nanoseconds
    recorder.close()
    [entry] = [e for e in json_documents(tmp_path / "b", AUDIT_TOPIC, AUDIT_SCHEMA)
               if e["node"] == "/right_tail/tail_controller"]
    assert entry["caller"] == "/lab/rig_operator" and entry["service"] == "/right_tail/tail_controller/set_parameters"
    assert entry["request"] == "law = 'cubic_velocity', rig.sample_rate_hz = 1.0"
    assert entry["response"].startswith("law -> set; rig.sample_rate_hz -> refused (")
    assert entry["line"] == controller.parameter_audit.entries[-1] and 0 < entry["t_ns"] <= before_ns
