"""The installed bridge and emulated target, each in its own process: armed, e-stopped, killed.

Armed and e-stopped over ROS; killed: the target (loss within its time, disarm, explicit re-arm) and a
controller (its tail to 0 V within the watchdog count, at the wire from the emulator's side).

Every wait is bounded generously (a loaded machine starts a process in seconds); what is asserted is the
order of events and counts in samples, never a wall-clock time. The processes run under the default
scheduler here (``realtime_priority`` 0, no locked memory): what is tested is the protocol's and the
safety's behaviour, which must not depend on real-time scheduling.
"""

import csv
import json
import math
import pathlib
import re
import subprocess
import sys
import time

import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from tail_common.cdr import decode_stamped_joint_state
from tail_common.config import to_mapping
from tail_common.parameters import TAILS
from tail_common.ros.node_main import make_executor
from tail_common.ros.qos import LOCKSTEP_QOS
from tail_common.testing import installed_executable
from tail_common.topics import ARM_SERVICE, DIAGNOSTICS_TOPIC, ESTOP_SERVICE, strain_topic
from tail_rig_bridge import protocol
from tail_rig_bridge.bridge_node import GAP_STATUS_NAME, STATUS_NAME
from tail_rig_bridge.calibration import load_calibration

#: Bound on every wait below (a loaded machine imports rclpy in seconds); never a timing assumption.
BOUND_S = 90.0
#: The processes under the default scheduler (module docstring).
TARGET_OS = ("--realtime-priority", "0", "--lock-memory", "false")
BRIDGE_OS = ("-p", "realtime_priority:=0", "-p", "lock_memory:=false")
STAND_IN = pathlib.Path(__file__).with_name("command_stand_in.py")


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
                status.update({v.key: v.value for v in s.values}, message=s.message,
                              statuses_received=status.get("statuses_received", 0) + 1)
            elif s.name == GAP_STATUS_NAME:
                values = {v.key: int(v.value) for v in s.values}
                status.setdefault("gap_statuses", []).append((values["first_missing_sample"],
                                                              values["missing_samples"]))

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


def _start_target(env, port="0", *extra):
    """The emulated target on ``port`` (0: a free one); (process, its port)."""
    target = _start([installed_executable("tail_rig_bridge", "tail_emulated_target"), "--port", port, *TARGET_OS,
                     *extra], env)
    line = target.stderr.readline().decode()
    assert "listening on" in line, line
    return target, line.split(":")[2].split()[0]


def _start_bridge(env, port, *params):
    args = [installed_executable("tail_rig_bridge", "tail_rig_bridge"), "--ros-args", "-p", f"target_port:={port}",
            *BRIDGE_OS]
    for p in params:
        args += ["-p", p]
    return _start(args, env)


def _calibration_at(path, rate_hz):
    """The shipped calibration at ``rate_hz`` (for the bridge and the target), written to ``path``."""
    values = to_mapping(load_calibration())
    values["sample_rate_hz"] = rate_hz
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": values}}))
    return load_calibration(str(path))


def _wire(path):
    """The emulator's wire record: (sample, status, right V, left V) per command datagram received."""
    with open(path) as f:
        return [(int(r["sample"]), int(r["status"]), float(r["right_v"]), float(r["left_v"]))
                for r in csv.DictReader(f)]


def _check_exits(procs, outputs):
    for p, (out, err) in zip(procs, outputs):
        assert b"Traceback" not in err and b"Traceback" not in out, err.decode()[-2000:]
        assert p.returncode == 0, err.decode()[-2000:]


def _spin_until(executor, condition, procs):
    deadline = time.monotonic() + BOUND_S
    while not condition():
        assert all(p.poll() is None for p in procs), [p.communicate() for p in procs]
        assert time.monotonic() < deadline
        executor.spin_once(timeout_sec=0.1)


def test_arm_and_estop_over_ros_reach_the_bridge_process_and_it_keeps_serving(client, ros_env):
    node, executor, status = client
    target, port = _start_target(ros_env, "0", "--net-loss", "0.01")  # (1 % of the datagrams lost: gaps)
    procs = [target]
    try:
        procs.append(_start_bridge(ros_env, port, "watchdog_samples:=20", "wait_for_controllers:=none"))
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
        _spin_until(executor, lambda: len(status.get("gap_statuses", ())) >= 3, procs)
        # each gap its own status on /diagnostics, with its range (first missing, count): in order, disjoint
        gaps = status["gap_statuses"]
        assert all(count >= 1 for _, count in gaps)
        assert all(a[0] + a[1] < b[0] for a, b in zip(gaps, gaps[1:]))
        assert all(p.poll() is None for p in procs), "a process died"
    finally:
        outputs = _stop(procs)
    _check_exits(procs, outputs)


def test_the_bridge_starts_the_target_only_once_its_strain_topics_have_their_subscribers(client, ros_env):
    # What a recorder needs: the target's sample 0 waits for it, so that its bag starts at t = 0.
    node, executor, status = client
    target, port = _start_target(ros_env)
    procs = [target, _start_bridge(ros_env, port, "wait_for_controllers:=none", "min_strain_subscribers:=1",
                                   "startup_timeout_s:=600.0")]
    first_stamp = {}

    def on_strain(tail, data):
        first_stamp.setdefault(tail, decode_stamped_joint_state(data)[0])

    try:
        # two statuses of the bridge (its 1 s timer; its 20 ms supervision has run many times before them)
        _spin_until(executor, lambda: status.get("statuses_received", 0) >= 2, procs)
        assert status["connected"] == "false" and status["hellos"] == "0"
        for t in TAILS:
            node.create_subscription(JointState, strain_topic(t), lambda m, t=t: on_strain(t, m), LOCKSTEP_QOS,
                                     raw=True)
        _spin_until(executor, lambda: len(first_stamp) == len(TAILS), procs)
        assert first_stamp == {t: 0 for t in TAILS}  # (stamps are sample x period: sample 0 on both tails)
        _spin_until(executor, lambda: status.get("connected") == "true", procs)
        assert int(status["hellos"]) >= 1
    finally:
        outputs = _stop(procs)
    _check_exits(procs, outputs)


def test_a_killed_target_disarms_the_bridge_and_a_restarted_one_needs_an_explicit_rearm(client, ros_env, tmp_path):
    node, executor, status = client
    arm = (SetBool, ARM_SERVICE, SetBool.Request(data=True))
    target, port = _start_target(ros_env)
    # (3 s: a target stalled by a loaded machine for a fraction of a second is not lost; the explicit-clock
    # test bounds the detection, this one its order and its consequences)
    bridge = _start_bridge(ros_env, port, "target_timeout_s:=3.0", "wait_for_controllers:=none")
    procs = [target, bridge]
    try:
        _spin_until(executor, lambda: status.get("connected") == "true", procs)
        assert _call(node, executor, *arm, procs).success
        _spin_until(executor, lambda: status.get("armed") == "true", procs)
        armed_at = int(status["sample"])
        target.kill()  # (SIGKILL: the target process dies, nothing is said on the wire)
        target.wait()
        _spin_until(executor, lambda: status.get("connected") == "false", [bridge])
        # reported and disarmed, in one status; the silence it reports is at least its configured time
        assert status["armed"] == "false" and status["target_losses"] == "1"
        assert "target lost" in status["error"] and status["message"] == status["error"]
        assert float(re.search(r"no sample for ([0-9.]+) s", status["error"]).group(1)) >= 3.0
        lost_after = int(re.search(r"after sample (\d+)", status["error"]).group(1))
        assert lost_after >= armed_at
        answer = _call(node, executor, *arm, [bridge])
        assert not answer.success and "no target" in answer.message
        wire = tmp_path / "wire.csv"
        target, _ = _start_target(ros_env, port, "--wire-record", str(wire))  # (the same port: a restart)
        procs = [target, bridge]
        _spin_until(executor, lambda: status.get("connected") == "true", procs)
        back_at = int(status["sample"])
        assert back_at > lost_after and status["armed"] == "false"  # (time continues; still disarmed)
        _spin_until(executor, lambda: int(status["sample"]) >= back_at + 1000, procs)
        assert status["armed"] == "false" and status["arms"] == "1"
        assert _call(node, executor, *arm, procs).success
        _spin_until(executor, lambda: status.get("armed") == "true" and int(status["sample"]) >= back_at + 1400, procs)
    finally:
        outputs = _stop(procs)
    _check_exits(procs, outputs)
    # at the wire, from the restarted target's side: disarmed over its first 1000 samples and more, armed
    # only after the explicit re-arm, and from then on
    armed = [(k, bool(st & protocol.ARMED)) for k, st, *_ in _wire(wire)]
    first = next(i for i, (_, a) in enumerate(armed) if a)
    assert armed[first][0] >= 1000 and all(a for _, a in armed[first:])


def test_a_killed_controller_s_tail_reaches_0_v_within_the_watchdog_count_at_the_wire(client, ros_env, tmp_path):
    # The rig at 250 Hz: the stand-ins (Python processes on a loaded machine) must answer most samples within
    # one period for their commands to reach the wire at all (a late answer is never sent).
    node, executor, status = client
    watchdog, volts, session = 50, 40.0, "skilled-controller"
    wire, calibration_file = tmp_path / "wire.csv", tmp_path / "calibration.yaml"
    cal = _calibration_at(calibration_file, 250.0)
    target, port = _start_target(ros_env, "0", "--wire-record", str(wire), "--calibration", str(calibration_file),
                                 "--integrator-substeps", "4")
    bridge = _start_bridge(ros_env, port, f"session_id:={session}", f"watchdog_samples:={watchdog}",
                           f"calibration_file:={calibration_file}")
    stand_in = {t: _start([sys.executable, str(STAND_IN), t, str(volts), session], ros_env) for t in TAILS}
    procs = [target, bridge, *stand_in.values()]
    alive = [target, bridge, stand_in["left"]]

    def applied(tail):
        return float(status.get(f"applied_voltage_{tail}_v", "nan"))

    try:
        _spin_until(executor, lambda: status.get("connected") == "true", procs)
        assert _call(node, executor, SetBool, ARM_SERVICE, SetBool.Request(data=True), procs).success
        _spin_until(executor, lambda: applied("right") == volts and applied("left") == volts, procs)
        killed_at = int(status["sample"])
        stand_in["right"].kill()  # (SIGKILL: the controller process dies mid-run)
        stand_in["right"].wait()
        _spin_until(executor, lambda: int(status["sample"]) > killed_at + 2 * watchdog and applied("right") == 0.0,
                    alive)
        assert status["armed"] == "true"  # (a dead controller stops its tail, not the rig)
    finally:
        outputs = _stop(procs)
    _check_exits(alive, [o for p, o in zip(procs, outputs) if p in alive])
    rows = _wire(wire)
    right = {k: v for k, st, v, _ in rows if st & protocol.RIGHT_VALID and st & protocol.ARMED}
    k_last = max(k for k, v in right.items() if abs(v - volts) < 1e-3)  # the dead controller's last answer
    after = [right[k] for k in sorted(right) if k > k_last]
    assert after and after[-1] == 0.0 and all(b <= a for a, b in zip(after, after[1:]))  # a ramp down, then 0 V
    k_zero = min(k for k in right if k > k_last and right[k] == 0.0)
    ramp = math.ceil(volts / (cal.max_pzt_slew_v_per_s * cal.sample_period_ns * 1e-9) - 1e-9)
    # held for the watchdog count (the target holds the last answer), then ramped at the slew limit
    assert watchdog < k_zero - k_last <= watchdog + ramp
    assert all(v == 0.0 for k, v in right.items() if k >= k_zero)
    # the other tail's controller lives: its answers still reach the wire after the dead one's tail is at 0 V
    assert any(abs(v - volts) < 1e-3 for k, st, _, v in rows if k > k_zero and st & protocol.LEFT_VALID)
