"""The installed bridge and emulated target, each in its own process, armed and e-stopped over ROS."""

import json
import subprocess
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from tail_common.ros.node_main import make_executor
from tail_common.testing import installed_executable
from tail_common.topics import ARM_SERVICE, DIAGNOSTICS_TOPIC, ESTOP_SERVICE
from tail_rig_bridge.bridge_node import STATUS_NAME

#: Bound on every wait below (a loaded machine imports rclpy in seconds); never a timing assumption.
BOUND_S = 90.0


def _start(args, env):
    return subprocess.Popen([str(a) for a in args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(2)
    outputs = []
    for p in procs:
        try:
            outputs.append(p.communicate(timeout=15))
        except subprocess.TimeoutExpired:
            p.kill()
            outputs.append(p.communicate())
    return outputs


@pytest.fixture
def client(ros_domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node("arm_test_client", context=context)
    executor = make_executor(context)
    executor.add_node(node)
    status = {}

    def on_diagnostics(msg):
        for s in msg.status:
            if s.name == STATUS_NAME:
                status.update({v.key: v.value for v in s.values}, message=s.message)

    node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diagnostics, 10)
    yield node, executor, status
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)


def _call(node, executor, kind, name, request, procs):
    cli = node.create_client(kind, name)
    deadline = time.monotonic() + BOUND_S
    while not cli.service_is_ready():
        assert all(p.poll() is None for p in procs), [p.communicate() for p in procs]
        assert time.monotonic() < deadline, f"{name} not discovered within {BOUND_S} s"
        executor.spin_once(timeout_sec=0.1)
    future = cli.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=BOUND_S)
    assert future.done(), f"no answer from {name}"
    node.destroy_client(cli)
    return future.result()


def _spin_until(executor, condition, procs):
    deadline = time.monotonic() + BOUND_S
    while not condition():
        assert all(p.poll() is None for p in procs), [p.communicate() for p in procs]
        assert time.monotonic() < deadline
        executor.spin_once(timeout_sec=0.1)


def test_arm_and_estop_over_ros_reach_the_bridge_process_and_it_keeps_serving(client, ros_env):
    node, executor, status = client
    target = _start([installed_executable("tail_rig_bridge", "tail_emulated_target"), "--port", "0"], ros_env)
    procs = [target]
    try:
        line = target.stderr.readline().decode()
        assert "listening on" in line, line
        port = line.split(":")[2].split()[0]
        procs.append(_start([installed_executable("tail_rig_bridge", "tail_rig_bridge"), "--ros-args",
                             "-p", f"target_port:={port}", "-p", "watchdog_samples:=20"], ros_env))
        _spin_until(executor, lambda: status.get("connected") == "true", procs)
        assert status["armed"] == "false"
        answer = _call(node, executor, SetBool, ARM_SERVICE, SetBool.Request(data=True), procs)
        assert answer.success and answer.message == "armed"
        # No controller answers: the watchdog warns (a second severity in the bridge's log) and the bridge
        # must go on serving -- it used to die there (rclpy refuses two severities from one call site).
        _spin_until(executor, lambda: int(status.get("watchdog_right", 0)) >= 1 and status.get("armed") == "true",
                    procs)
        answer = _call(node, executor, SetBool, ARM_SERVICE, SetBool.Request(data=True), procs)
        assert answer.success and answer.message == "already armed"
        answer = _call(node, executor, Trigger, ESTOP_SERVICE, Trigger.Request(), procs)
        assert answer.success
        _spin_until(executor, lambda: status.get("armed") == "false" and status.get("estops") == "1", procs)
        assert json.loads(status["calibration"])["sample_rate_hz"] > 0
        assert all(p.poll() is None for p in procs), "a process died"
    finally:
        outputs = _stop(procs)
    for p, (out, err) in zip(procs, outputs):
        assert b"Traceback" not in err and b"Traceback" not in out, err.decode()[-2000:]
        assert p.returncode == 0, err.decode()[-2000:]
