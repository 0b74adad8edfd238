"""The node graph: installation, start/stop, bad input, lockstep determinism, timeouts, real time."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from rclpy.node import Node
from std_msgs.msg import String

from tail_bringup.graph import InProcessGraph, ProcessGraph
from tail_bringup.graph_spec import GraphSpec
from tail_common.acquisition import STANDARD_GRAVITY_M_S2
from tail_common.parameters import TAILS, default_plant_parameters_path, load_plant_parameters
from tail_common.ros.collector import SampleCollector
from tail_common.ros.qos import LATCHED_QOS
from tail_common.testing import install_prefix, installed_executable
from tail_common.topics import PROGRESS_TOPIC
from tail_excitation.programs import load_program, write_program
from tail_model.rig import RigConfig
from tail_model.simulation import simulate

HELPERS = pathlib.Path(__file__).parent / "helpers"
PACKAGES = {
    "tail_common": [],
    "tail_model": [],
    "tail_excitation": ["excitation_generator"],
    "tail_plant_sim": ["plant_simulator"],
    "tail_controllers": ["tail_controller"],
    "tail_bags": ["bag_recorder", "bag_player", "bag_info"],
    "tail_identification": ["identify_parameters", "identification_node"],
    "tail_analysis": ["response_curves", "attractor_census", "response_overlay", "train_neurocontroller"],
    "tail_studies": ["run_study"],
    "tail_bringup": ["main_job", "run_experiment"],
}

SCENARIO = {
    "excitation_program": {
        "output": "shaker",
        "steps": [{"kind": "sine", "amplitude_g": 3.0, "frequency_hz": 18.0, "duration_s": 0.4, "phase_rad": 0.0},
                  {"kind": "frequency_sweep", "amplitude_g": 3.0, "start_hz": 17.9, "stop_hz": 18.1, "step_hz": 0.1,
                   "settle_s": 0.2, "measure_s": 0.1}],
        "events": [{"kind": "pluck", "at_s": 0.05, "tail": "right", "strain_ue": 20.0},
                   {"kind": "hammer", "at_s": 0.3, "tail": "left", "peak_force_ue_per_s2": 5e4}],
    }
}


@pytest.fixture
def program_file(tmp_path):
    path = tmp_path / "program.yaml"
    path.write_text(yaml.safe_dump(SCENARIO))
    return path


def _reference(program_file, duration_s, seed=0):
    """The ROS-free simulation of the same scenario."""
    return simulate(load_plant_parameters(), RigConfig(seed=seed), load_program(program_file), duration_s)


def _run_in_process(program_file, ros_domain, duration_s, generator_extra=None, seed=0):
    plant = {"duration_s": duration_s, "rig.seed": seed}
    generator = {"program_file": str(program_file), **(generator_extra or {})}
    with InProcessGraph(GraphSpec.from_parameters(plant, generator, {t: {"law": "zero"} for t in TAILS}),
                        extra=(lambda c: SampleCollector(context=c),), domain_id=ros_domain) as g:
        assert g.spin_until(lambda: g.plant.done, timeout_s=120)
        assert g.plant.fault is None
        collector = g.extra[0]
        # The last commands may still be in flight when the plant finishes.
        g.spin_until(lambda: len(collector._command["left"]) >= g.plant.rig.k
                     and len(collector._command["right"]) >= g.plant.rig.k, timeout_s=5, stop_when_done=False)
        counters = dict(g.plant.counters)
        record = g.extra[0].record()
    return record, counters


def test_every_package_is_installed_with_its_index_marker_executables_and_config():
    for pkg, executables in PACKAGES.items():
        prefix = install_prefix(pkg)
        assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file()
        assert (prefix / "share" / pkg / "package.xml").is_file()
        for exe in executables:
            assert os.access(installed_executable(pkg, exe), os.X_OK)
    assert (install_prefix("tail_common") / "share" / "tail_common" / "config" / "plant_params.yaml").is_file()
    assert (install_prefix("tail_model") / "share" / "tail_model" / "config" / "rig.yaml").is_file()
    assert (install_prefix("tail_bringup") / "share" / "tail_bringup" / "launch" / "rig.launch.py").is_file()


def test_in_process_lockstep_is_bit_identical_to_the_ros_free_simulation_and_repeatable(program_file, ros_domain):
    duration = 1.0
    ref = _reference(program_file, duration)
    first, counters = _run_in_process(program_file, ros_domain, duration)
    assert len(first.t_ns) == len(ref.t_s) == 2000
    assert np.array_equal(first.t_ns, np.arange(2000) * 500_000)
    assert np.array_equal(first.strain_ue, ref.strain_ue)
    assert np.array_equal(first.excitation_force_ue_per_s2, ref.excitation_force_ue_per_s2)
    assert np.array_equal(first.base_accel_m_s2, ref.base_accel_g * STANDARD_GRAVITY_M_S2)
    assert np.array_equal(first.voltage_v, np.zeros((2000, 2)))
    assert counters["command_timeouts_right"] == counters["command_timeouts_left"] == 0
    # The scenario really exercises the pluck, the hammer and the retuned sine.
    assert np.abs(ref.strain_ue[:, 0]).max() > 15.0 and ref.excitation_force_ue_per_s2[:, 1].max() > 1e4
    second, _ = _run_in_process(program_file, ros_domain, duration)
    assert np.array_equal(second.strain_ue, first.strain_ue)


def test_plant_waiting_for_late_segments_changes_nothing(program_file, ros_domain):
    """With almost no lookahead the plant must wait at every segment boundary; samples stay identical."""
    ref = _reference(program_file, 0.8)
    record, counters = _run_in_process(program_file, ros_domain, 0.8, {"lookahead_s": 1e-4})
    assert np.array_equal(record.strain_ue, ref.strain_ue)
    assert counters["excitation_timeouts"] == 0


def test_different_seed_changes_only_the_noise(program_file, ros_domain):
    a = _reference(program_file, 0.5, seed=0)
    b = _reference(program_file, 0.5, seed=1)
    diff = np.abs(a.strain_ue - b.strain_ue)
    assert diff.max() > 0.0
    assert diff.max() < 2.0  # measurement noise is 1 mV = 0.19 ue rms
    assert np.array_equal(a.state, b.state)


def test_process_graph_is_bit_identical_to_the_ros_free_simulation(program_file, ros_domain, ros_env):
    import rclpy

    from tail_common.ros.node_main import make_executor

    duration = 0.5
    ref = _reference(program_file, duration)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    collector = SampleCollector(context=context)
    executor = make_executor(context)
    executor.add_node(collector)
    try:
        plant = {"duration_s": duration, "shutdown_when_done": True, "min_strain_subscribers": 2}
        with ProcessGraph(GraphSpec.from_parameters(plant, {"program_file": str(program_file)}, {t: {} for t in TAILS}),
                          env=ros_env) as g:
            deadline = time.monotonic() + 60
            while g.processes["plant_simulator"].poll() is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            assert g.processes["plant_simulator"].returncode == 0
            end = time.monotonic() + 1.0
            while time.monotonic() < end:  # let the last samples arrive
                executor.spin_once(timeout_sec=0.05)
            codes = g.close()
        assert all(code == 0 for code in codes.values()), codes
        record = collector.record()
    finally:
        executor.shutdown()
        collector.destroy_node()
        rclpy.shutdown(context=context)
    assert len(record.t_ns) == 1000
    assert np.array_equal(record.strain_ue, ref.strain_ue)


def test_killed_and_missing_controllers_time_out_are_counted_and_hold_the_last_command(program_file, ros_domain,
                                                                                       ros_env):
    plant = {"duration_s": 1.0, "command_timeout_s": 0.3, "resend_period_s": 0.05, "startup_timeout_s": 5.0}
    responder = subprocess.Popen([sys.executable, str(HELPERS / "constant_controller.py"), "right", "2.0"],
                                 env=ros_env, start_new_session=True)
    try:
        with InProcessGraph(GraphSpec.from_parameters(plant, {"program_file": str(program_file)},
                                                      {"right": None, "left": None}), domain_id=ros_domain) as g:
            assert g.spin_until(lambda: g.plant.rig.k >= 300, timeout_s=30)
            # The left controller never existed: counted once at start-up, then no longer waited for.
            assert g.plant.counters["command_timeouts_left"] == 1
            assert g.plant.counters["command_timeouts_right"] == 0
            assert g.plant._voltage[0] == 2.0
            responder.kill()  # SIGKILL the right controller mid-run
            responder.wait()
            t0 = time.monotonic()
            assert g.spin_until(lambda: g.plant.done, timeout_s=30)
            # One 0.3 s timeout, then free running. Waiting a timeout at every remaining sample would take
            # 1700 x 0.3 s = 510 s; 20 s leaves room for a loaded machine, not for that.
            assert time.monotonic() - t0 < 20.0
            assert g.plant.counters["command_timeouts_right"] == 1
            assert g.plant.counters["resends"] >= 1
            assert g.plant._voltage == [2.0, 0.0]  # the killed controller's last command is held
            assert g.plant.rig.k == 2000
    finally:
        if responder.poll() is None:
            responder.kill()
            responder.wait()


def test_realtime_mode_runs_free_on_the_wall_clock(program_file, ros_domain):
    plant = {"mode": "realtime", "duration_s": 0.5, "wait_for_controllers": "right", "startup_timeout_s": 0.5}
    with InProcessGraph(GraphSpec.from_parameters(plant, {"program_file": str(program_file)},
                                                  {"right": None, "left": None}), domain_id=ros_domain) as g:
        assert g.spin_until(lambda: g.plant.state == "running", timeout_s=30)
        t0 = time.monotonic()
        assert g.spin_until(lambda: g.plant.done, timeout_s=60)
        elapsed = time.monotonic() - t0
        assert g.plant.rig.k == 1000
        assert elapsed > 0.45  # never faster than real time
        assert g.plant.counters["late_commands"] == 1000  # nobody answered: every command late, held


def test_generator_reports_progress_through_the_program(program_file, ros_domain):
    reports = []

    def listener(context):
        node = Node("progress_listener", context=context)
        node.create_subscription(String, PROGRESS_TOPIC, lambda m: reports.append(json.loads(m.data)), LATCHED_QOS)
        return node

    with InProcessGraph(GraphSpec.from_parameters({"duration_s": 1.4}, {"program_file": str(program_file)},
                                                  {t: {} for t in TAILS}),
                        extra=(listener,), domain_id=ros_domain) as g:
        assert g.spin_until(lambda: g.plant.done, timeout_s=60)
        g.spin_until(lambda: bool(reports) and reports[-1]["done"], timeout_s=5, stop_when_done=False)
    steps = [(r["step_index"], r["stage"]) for r in reports]
    assert (0, "run") in steps and (1, "settle") in steps and (1, "measure") in steps and (3, "measure") in steps
    assert reports[-1]["done"] and reports[-1]["step_count"] == 4
    left = [r["program_time_left_s"] for r in reports if not r["done"]]
    assert left == sorted(left, reverse=True)


def test_generator_holds_the_program_until_its_segment_subscribers_are_matched(program_file, ros_domain):
    import rclpy

    from tail_common.ros.node_main import make_executor
    from tail_common.topics import SEGMENTS_TOPIC
    from tail_excitation.generator_node import ExcitationGeneratorNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    got = {"first": [], "second": []}
    nodes = []
    try:
        generator = ExcitationGeneratorNode(context=context, parameter_overrides=[
            rclpy.parameter.Parameter("program_file", value=str(program_file)),
            rclpy.parameter.Parameter("min_segment_subscribers", value=2)])
        first = Node("first_listener", context=context)
        first.create_subscription(String, SEGMENTS_TOPIC, got["first"].append, LATCHED_QOS)
        nodes += [generator, first]
        executor = make_executor(context)
        for n in nodes:
            executor.add_node(n)

        def spin(seconds, until=lambda: False):
            end = time.monotonic() + seconds
            while time.monotonic() < end and not until():
                executor.spin_once(timeout_sec=0.05)

        spin(1.5)  # one subscriber of two: nothing is published, however long it waits
        assert got["first"] == [] and generator._published == []
        second = Node("second_listener", context=context)
        second.create_subscription(String, SEGMENTS_TOPIC, got["second"].append, LATCHED_QOS)
        nodes.append(second)
        executor.add_node(second)
        spin(30.0, until=lambda: got["first"] and got["second"])
        assert got["first"] and [m.data for m in got["first"]] == [m.data for m in got["second"]]
        executor.shutdown()
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown(context=context)


def _start(exe, *args, env):
    return subprocess.Popen([str(exe), *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)


def _wait_for_nodes(names, domain, procs, timeout_s=60.0):
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("startup_watcher", context=context)
    try:
        deadline = time.monotonic() + timeout_s
        while not names <= set(node.get_node_names()):
            assert time.monotonic() < deadline, f"nodes not up after {timeout_s} s: {node.get_node_names()}"
            assert all(p.poll() is None for p in procs), [p.communicate() for p in procs if p.poll() is not None]
            time.sleep(0.1)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_executables_shut_down_cleanly(sig, ros_domain, ros_env, program_file):
    commands = [
        (installed_executable("tail_plant_sim", "plant_simulator"), "--ros-args", "-p", "wait_for_controllers:=none"),
        (installed_executable("tail_excitation", "excitation_generator"), "--ros-args", "-p",
         f"program_file:={program_file}", "-p", "use_sim_time:=true"),
        (installed_executable("tail_controllers", "tail_controller"), "--ros-args", "-r", "__ns:=/right_tail"),
    ]
    procs = []
    try:
        for command in commands:  # (started inside the try: a failure after the first start kills it)
            procs.append(_start(*command, env=ros_env))
        # Signal only once every node is up in the ROS graph (rclpy's handlers are installed by then);
        # a fixed sleep would race the imports on a loaded machine.
        _wait_for_nodes({"plant_simulator", "excitation_generator", "tail_controller"}, ros_domain, procs)
        time.sleep(0.5)
        assert all(p.poll() is None for p in procs), [p.communicate() for p in procs if p.poll() is not None]
        for p in procs:
            p.send_signal(sig)
        outputs = [p.communicate(timeout=10) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, (out, err) in zip(procs, outputs):
        assert p.returncode == 0, err.decode()
        assert b"Traceback" not in err and b"Traceback" not in out


def _run_bad(exe, *args, env):
    p = subprocess.run([str(exe), "--ros-args", *args], env=env, capture_output=True, timeout=60)
    lines = [line for line in p.stderr.decode().splitlines() if line.strip()]
    return p.returncode, lines


def test_plant_refuses_a_model_file_with_a_missing_value(tmp_path, ros_env):
    doc = yaml.safe_load(default_plant_parameters_path().read_text())
    del doc["/**"]["ros__parameters"]["right"]["cubic_stiffness_per_s2_ue2"]
    bad = tmp_path / "model.yaml"
    bad.write_text(yaml.safe_dump(doc))
    code, lines = _run_bad(installed_executable("tail_plant_sim", "plant_simulator"), "-p", f"model_file:={bad}",
                           env=ros_env)
    assert code == 2 and len(lines) == 1
    assert "missing field right.cubic_stiffness_per_s2_ue2" in lines[0] and str(bad) in lines[0]


def test_plant_refuses_a_wrong_signed_value_and_a_too_slow_rate(ros_env):
    exe = installed_executable("tail_plant_sim", "plant_simulator")
    code, lines = _run_bad(exe, "-p", "model.left.linear_damping_per_s:=-0.02", env=ros_env)
    assert code == 2 and len(lines) == 1
    assert "model.left.linear_damping_per_s = -0.02 is out of range; accepted: >= 0 (1/s)" in lines[0]
    code, lines = _run_bad(exe, "-p", "rig.sample_rate_hz:=100.0", env=ros_env)
    assert code == 2 and len(lines) == 1
    assert "sample_rate_hz x integrator_substeps = 100 Hz is too slow" in lines[0] and "accepted" in lines[0]
    code, lines = _run_bad(exe, "-p", "rig.sample_rate_hz:=fast", env=ros_env)
    assert code == 2 and len(lines) == 1 and "rig.sample_rate_hz" in lines[0]


def test_generator_refuses_an_unknown_program_field(tmp_path, ros_env):
    bad = tmp_path / "program.yaml"
    bad.write_text(yaml.safe_dump({"excitation_program": {
        "steps": [{"kind": "sine", "amplitude_g": 3.0, "frequency_hz": 18.0, "dwell_s": 5.0}]}}))
    code, lines = _run_bad(installed_executable("tail_excitation", "excitation_generator"), "-p",
                           f"program_file:={bad}", env=ros_env)
    assert code == 2 and len(lines) == 1
    assert "unknown field excitation_program.steps[0].dwell_s" in lines[0]


def test_controller_refuses_a_namespace_that_names_no_tail(ros_env):
    code, lines = _run_bad(installed_executable("tail_controllers", "tail_controller"), "-r", "__ns:=/middle_tail",
                           env=ros_env)
    assert code == 2 and len(lines) == 1 and "name no tail" in lines[0]


def test_program_written_by_the_main_job_is_loadable(tmp_path):
    from tail_bringup.main_job import parametric_resonance_program

    p = parametric_resonance_program(3.0, 18.0, "right", 5.0, 0.5)
    write_program(tmp_path / "p.yaml", p)
    assert load_program(tmp_path / "p.yaml") == p
