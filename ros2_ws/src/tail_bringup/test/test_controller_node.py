"""The controller node: lockstep identity with the ROS-free simulation, parameters, enable, safety, power."""

import math
import subprocess
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from tail_bringup.graph import InProcessGraph, ProcessGraph, local_collector
from tail_bringup.graph_spec import GraphSpec
from tail_common.parameters import TAILS, load_plant_parameters
from tail_common.ros.collector import SampleCollector
from tail_common.ros.description import publish_rig_description
from tail_common.ros.node_main import make_executor
from tail_common.ros.qos import LOCKSTEP_QOS
from tail_common.ros.stamps import ns_from_stamp, stamp_from_ns
from tail_common.session import tag_frame
from tail_common.testing import installed_executable
from tail_common.topics import command_topic, enable_service, power_topic, strain_topic
from tail_controllers.controller_node import TailControllerNode
from tail_controllers.core import make_controllers
from tail_excitation.programs import load_program, program_from_mapping, write_program
from tail_model.rig import RigConfig, describe
from tail_model.simulation import simulate

PLANT = load_plant_parameters()
RIG = RigConfig()
PERIOD_NS = 500_000

# Both tails start with cubic feedback disabled; at 0.3 s both are enabled with a new gain; at 0.6 s the
# left one changes to PPF tuned to the response frequency the generator gives (9 Hz): events, run-time
# parameters, a crossfade and frequency tracking, all in lockstep.
PROGRAM = {
    "output": "shaker",
    "steps": [{"kind": "sine", "amplitude_g": 3.0, "frequency_hz": 18.0, "duration_s": 0.0, "phase_rad": 0.0}],
    "events": [{"kind": "pluck", "at_s": 0.05, "tail": "right", "strain_ue": 20.0},
               {"kind": "controller", "at_s": 0.3, "tail": "both", "enabled": True,
                "parameters": {"cubic_velocity.gain_s_per_ue2": 4.0e-4}},
               {"kind": "controller", "at_s": 0.6, "tail": "left", "parameters": {"law": "ppf", "ppf.gain": 0.3}}],
}
START = {"law": "cubic_velocity", "enabled": False}


@pytest.fixture
def program_file(tmp_path):
    path = tmp_path / "program.yaml"
    write_program(path, program_from_mapping(PROGRAM))
    return path


def _reference(program_file, duration_s):
    cores = make_controllers(PLANT, RIG, START)
    return simulate(PLANT, RIG, load_program(program_file), duration_s, cores), cores


def test_lockstep_graph_with_real_laws_and_program_events_is_bit_identical_to_simulate(program_file, ros_domain):
    duration = 1.0
    ref, cores = _reference(program_file, duration)
    with InProcessGraph(GraphSpec.from_parameters({"duration_s": duration}, {"program_file": str(program_file)},
                                                  {t: START for t in TAILS}),
                        extra=(lambda c: SampleCollector(context=c),), domain_id=ros_domain) as g:
        assert g.spin_until(lambda: g.plant.done, timeout_s=120)
        collector = g.extra[0]
        g.spin_until(lambda: all(len(collector._command[t]) >= 2000 for t in TAILS), timeout_s=5,
                     stop_when_done=False)
        record = collector.record()
        left = g.controllers["left"]
        assert left.get_parameter("law").value == "ppf" and left.get_parameter("ppf.gain").value == 0.3
        assert g.controllers["right"].get_parameter("enabled").value is True
        assert left.core.applied_events == 2 and g.plant.counters["command_timeouts_right"] == 0
    assert np.array_equal(record.strain_ue, ref.strain_ue)
    assert np.array_equal(record.voltage_v, ref.voltage_v)
    # The run really exercised the laws: nothing before 0.3 s, then both commands, PPF on the left.
    assert np.all(ref.voltage_v[ref.t_s < 0.3] == 0.0)
    assert np.all(np.abs(ref.voltage_v[ref.t_s > 0.35]).max(axis=0) > 1.0)
    assert cores["left"].law.name == "ppf" and cores["left"].law.filter_frequency_hz == pytest.approx(9.0)


def test_process_graph_with_cubic_and_ppf_controllers_is_bit_identical_to_simulate(program_file, ros_domain, ros_env,
                                                                                   tmp_path):
    duration = 0.5
    laws = {"right": {"law": "cubic_velocity"}, "left": {"law": "ppf"}}
    program = load_program(program_file)
    cores = {t: make_controllers(PLANT, RIG, laws[t], tails=(t,))[t] for t in TAILS}
    ref = simulate(PLANT, RIG, program, duration, cores)
    plant = {"duration_s": duration, "shutdown_when_done": True, "min_strain_subscribers": 2}
    # The controllers join the loop once the plant and the collector are matched to their commands: the
    # collector then sees every command from the first (a late match lost 950 of 1000 under load).
    laws = {t: {**law, "min_command_subscribers": 2} for t, law in laws.items()}
    with local_collector(ros_domain) as (collector, executor):
        with ProcessGraph(GraphSpec.from_parameters(plant, {"program_file": str(program_file)}, laws), env=ros_env,
                          log_dir=tmp_path) as g:
            assert g.spin_until_plant_exits(executor, timeout_s=90) == 0
            codes = g.close()
        assert all(code == 0 for code in codes.values()), codes
        record = collector.record()
    # Lockstep is exact only if no wall-clock fallback fired (a startup, command or segment timeout):
    # say which one did rather than only that the numbers differ. (The controllers' watchdog warning
    # once the plant has exited is expected and not a fallback during the run.)
    fallbacks = ("starting without", "did not answer", "no excitation", "ERROR")
    warnings = [line for log in sorted(tmp_path.glob("*.log")) for line in log.read_text().splitlines()
                if any(f in line for f in fallbacks)]
    assert not warnings, warnings
    # The collector (a Python subscriber on a loaded 2-core machine) may still miss samples; the controllers
    # and the plant never do (the plant waits for every answer).
    k = record.t_ns // PERIOD_NS
    seen = ~np.isnan(record.voltage_v).any(axis=1)
    assert len(k) > 800 and seen.sum() > 800
    assert np.array_equal(record.strain_ue, ref.strain_ue[k])
    assert np.array_equal(record.voltage_v[seen], ref.voltage_v[k[seen]])
    assert np.abs(ref.voltage_v).max() > 1.0


class _Bench:
    """A controller node and a stand-in rig in one executor: publish a sample, wait for its answer."""

    def __init__(self, domain, rig=RIG, **parameters):
        parameters.setdefault("segment_wait_s", 0.05)  # there is no excitation generator here
        self.period_ns = rig.sample_period_ns
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = TailControllerNode(context=self.context, namespace="/right_tail",
                                       parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()])
        self.rig = Node("stand_in_rig", context=self.context)
        self.description = publish_rig_description(self.rig, describe(rig, "bench"))  # the rig's facts, latched
        self.strain = self.rig.create_publisher(JointState, strain_topic("right"), LOCKSTEP_QOS)
        self.commands = {}
        self.sequence = []
        self.answers = 0
        self.extra_commands = []
        self.power = []
        self.diagnostics = []
        self.rig.create_subscription(JointState, command_topic("right"), self._on_command, LOCKSTEP_QOS)
        self.rig.create_subscription(Vector3Stamped, power_topic("right"), self.power.append, 10)
        self.rig.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 10)
        self.enable = self.rig.create_client(SetBool, enable_service("right"))
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.rig)
        self.spin_until(lambda: self.strain.get_subscription_count() > 0 and self.enable.service_is_ready())

    def _on_command(self, msg):
        stamp = ns_from_stamp(msg.header.stamp)
        self.sequence.append((stamp, msg.effort[0]))  # every command, in the order it was published
        if stamp % PERIOD_NS:
            self.extra_commands.append((time.monotonic(), stamp, msg.effort[0]))
        else:
            assert self.commands.setdefault(stamp, msg.effort[0]) == msg.effort[0]  # a re-send: the same answer
            self.answers += 1

    def spin_until(self, condition, timeout_s=10.0):
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline, "timed out"
            self.executor.spin_once(timeout_sec=0.01)

    def sample(self, k, strain, session="bench", stamp_ns=None):
        """A strain sample of this bench's rig (session ``bench``), stamped t_k (or ``stamp_ns``)."""
        msg = JointState(name=["right_tail"], position=[] if strain is None else [float(strain)], effort=[0.0])
        msg.header.stamp = stamp_from_ns(k * PERIOD_NS if stamp_ns is None else stamp_ns)
        msg.header.frame_id = tag_frame("right_tail_gage", session)
        return msg

    def send(self, k, strain):
        self.strain.publish(self.sample(k, strain))
        self.spin_until(lambda: k * PERIOD_NS in self.commands)
        return self.commands[k * PERIOD_NS]

    def call_enable(self, flag):
        future = self.enable.call_async(SetBool.Request(data=flag))
        self.spin_until(future.done)
        return future.result()

    def close(self):
        self.executor.shutdown()
        self.rig.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def bench(ros_domain):
    benches = []

    def make(rig=RIG, **parameters):
        benches.append(_Bench(ros_domain, rig, **parameters))
        return benches[-1]

    yield make
    for b in benches:
        b.close()


def test_a_controller_joins_the_loop_only_once_its_command_topic_has_the_subscribers_it_waits_for(ros_domain):
    # record_run's recorder must hold every command: a subscription matched after the first commands misses
    # them (a CI run lost 726 of 1000). The controller subscribes to its strain -- which the plant waits for --
    # only once min_command_subscribers subscriptions are matched to its command topic.
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = TailControllerNode(context=context, namespace="/right_tail",
                              parameter_overrides=[Parameter("min_command_subscribers", value=2),
                                                   Parameter("segment_wait_s", value=0.05)])
    rig = Node("stand_in_rig", context=context)
    executor = make_executor(context)
    try:
        publish_rig_description(rig, describe(RIG, "bench"))
        strain = rig.create_publisher(JointState, strain_topic("right"), LOCKSTEP_QOS)
        answers = {"plant": [], "recorder": []}
        rig.create_subscription(JointState, command_topic("right"), answers["plant"].append, LOCKSTEP_QOS)
        for n in (node, rig):
            executor.add_node(n)

        def spin_until(condition, timeout_s=20.0):
            deadline = time.monotonic() + timeout_s
            while not condition():
                assert time.monotonic() < deadline, "timed out"
                executor.spin_once(timeout_sec=0.01)

        spin_until(lambda: node.core is not None and node._pub.get_subscription_count() == 1)
        quiet_until = time.monotonic() + 0.5
        spin_until(lambda: time.monotonic() > quiet_until)
        assert strain.get_subscription_count() == 0  # one command subscriber of two: not in the loop yet
        recorder = Node("stand_in_recorder", context=context)
        recorder.create_subscription(JointState, command_topic("right"), answers["recorder"].append, LOCKSTEP_QOS)
        executor.add_node(recorder)
        spin_until(lambda: strain.get_subscription_count() == 1)
        msg = JointState(name=["right_tail"], position=[1.0], effort=[0.0])
        msg.header.frame_id = tag_frame("right_tail_gage", "bench")
        strain.publish(msg)
        spin_until(lambda: answers["plant"] and answers["recorder"])  # the first command reaches both
        assert ns_from_stamp(answers["recorder"][0].header.stamp) == 0
        recorder.destroy_node()
    finally:
        executor.shutdown()
        rig.destroy_node()
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_parameters_change_while_running_validated_with_their_reasons(bench):
    b = bench()
    node = b.node
    results = node.set_parameters([Parameter("law", value="ppf"), Parameter("ppf.damping_ratio", value=0.3)])
    assert all(r.successful for r in results) and node.core.settings.law == "ppf"
    assert node.core.settings.ppf.damping_ratio == 0.3
    # 1.0 passes the descriptor's inclusive range [0, 1] and is refused by the settings' own check (< 1).
    bad = node.set_parameters([Parameter("ppf.damping_ratio", value=1.0)])[0]
    assert not bad.successful and "ppf.damping_ratio = 1.0 is out of range; accepted: >= 0 and < 1" in bad.reason
    assert "out of range" in node.set_parameters([Parameter("ppf.damping_ratio", value=1.5)])[0].reason
    assert node.core.settings.ppf.damping_ratio == 0.3 and node.get_parameter("ppf.damping_ratio").value == 0.3
    assert not node.set_parameters([Parameter("law", value="pid")])[0].successful
    assert not node.set_parameters([Parameter("safety.voltage_limit_v", value=900.0)])[0].successful  # read-only
    assert node.core.setup.safety.voltage_limit_v == 200.0
    d = node.describe_parameter("ppf.damping_ratio")
    assert "damping_ratio" in d.name and "[>= 0 and < 1]" in d.description
    assert d.floating_point_range[0].from_value == 0.0 and d.floating_point_range[0].to_value == 1.0
    assert "one of: zero, linear_velocity, cubic_velocity, ppf, saturation" in node.describe_parameter(
        "law").additional_constraints
    assert node.describe_parameter("safety.voltage_limit_v").read_only


# Each change the first probe of the running graph found killing the controller (their checks ran only when
# the estimator, filter or law was rebuilt, outside the on-set callback): refused at set time, the running law
# untouched -- the same object, the same settings, the same next command as a controller never asked.
_REFUSED_AT_SET_TIME = [
    ("cubic_velocity", 2000.0, {"velocity.observer_bandwidth_hz": 1e9}, "too high for 2000 Hz sampling"),
    ("cubic_velocity", 2000.0, {"law": "neural"}, "trained at sample rate 1000.0 Hz"),
    ("cubic_velocity", 2000.0, {"tracker.band_high_hz": 5000.0}, "below Nyquist (1000 Hz)"),
    ("cubic_velocity", 2000.0, {"velocity.lowpass_corner_hz": 5000.0}, "below Nyquist (1000 Hz)"),
    ("neural", 1000.0, {"neural.weights_file": "neural_weights_left.json"}, "is for the left tail"),
]


@pytest.mark.parametrize("law, rate_hz, change, reason", _REFUSED_AT_SET_TIME,
                         ids=[next(iter(c[2])) + "=" + str(next(iter(c[2].values()))) for c in _REFUSED_AT_SET_TIME])
def test_a_change_the_law_cannot_run_with_is_refused_at_set_time_and_the_running_law_stays(
        bench, law, rate_hz, change, reason):
    import dataclasses

    from tail_common.resources import package_config_path
    import tail_controllers

    rig = dataclasses.replace(RIG, sample_rate_hz=rate_hz)
    config = package_config_path("tail_controllers", tail_controllers.__file__, "neural_weights_left.json").parent
    change = {k: str(config / v) if k == "neural.weights_file" else v for k, v in change.items()}
    b = bench(rig, law=law)
    period_ns = rig.sample_period_ns
    strain = 30.0 * np.sin(2 * np.pi * 9.0 * np.arange(60) * period_ns * 1e-9)

    def send(k, x):
        b.strain.publish(b.sample(0, x, stamp_ns=k * period_ns))
        b.spin_until(lambda: k * period_ns in b.commands)
        return b.commands[k * period_ns]

    volts = [send(k, x) for k, x in enumerate(strain[:30])]
    law_object, settings = b.node.core.law, b.node.core.settings
    results = b.node.set_parameters([Parameter(k, value=v) for k, v in change.items()])
    assert not results[0].successful and reason in results[0].reason, results[0].reason
    assert b.node.core.law is law_object and b.node.core.settings == settings
    assert all(b.node.get_parameter(k).value != v for k, v in change.items())
    volts += [send(k, x) for k, x in enumerate(strain[30:], start=30)]
    core = make_controllers(PLANT, rig, {"law": law}, tails=("right",))["right"]
    assert volts == [core.step(k * period_ns, x) for k, x in enumerate(strain)]
    assert np.abs(volts).max() > 0.0 or law == "neural"


def test_enable_service_switches_the_output_bumplessly_and_power_is_published(bench):
    settings = {"law": "linear_velocity", "transfer_time_s": 0.05, "power.publish_every_samples": 10}
    b = bench(**settings)
    strain = 40.0 * np.sin(2 * np.pi * 9.0 * np.arange(800) * PERIOD_NS * 1e-9)
    volts = [b.send(k, x) for k, x in enumerate(strain[:300])]
    # A re-sent sample (the plant re-sends an unanswered one) gets the same command; the law does not step.
    steps, answers = b.node.core.samples, b.answers
    b.strain.publish(b.sample(299, 123.0))
    b.spin_until(lambda: b.answers == answers + 1)
    assert b.node.core.samples == steps
    response = b.call_enable(False)
    assert response.success and "disabled" in response.message
    assert b.node.get_parameter("enabled").value is False
    volts += [b.send(k, x) for k, x in enumerate(strain[300:600], start=300)]
    assert b.call_enable(True).success
    volts += [b.send(k, x) for k, x in enumerate(strain[600:], start=600)]
    # Exactly the core's commands with the same switches at the same samples.
    core = make_controllers(PLANT, RIG, {k: v for k, v in settings.items() if not k.startswith("power")},
                            {"power.publish_every_samples": 10}, tails=("right",))["right"]
    expected = []
    for k, x in enumerate(strain):
        if k in (300, 600):
            core.set_enabled(k == 600)
        expected.append(core.step(k * PERIOD_NS, x))
    assert volts == expected
    v = np.array(volts)
    assert np.abs(v[250:300]).max() > 30.0 and np.all(v[400:600] == 0.0)  # on, then off after the 0.05 s ramp
    assert np.abs(np.diff(v)).max() < 6.0  # no jump (the law itself changes by up to 3.5 V per sample)
    # Power: every 10th sample, stamped with it, P = C (V_k^2 - V_k-1^2) / (2 h), mean and peak |P|.
    b.spin_until(lambda: len(b.power) >= 80)
    c = b.node.setup.power.capacitance_f
    previous = np.concatenate([[0.0], v[:-1]])
    p = c * (v * v - previous * previous) / (2 * PERIOD_NS * 1e-9)
    for msg in b.power:
        k = ns_from_stamp(msg.header.stamp) // PERIOD_NS
        assert (k + 1) % 10 == 0
        assert msg.vector.x == pytest.approx(p[k], rel=1e-12, abs=1e-18)
        window = np.abs(p[max(0, k - 1999): k + 1])  # power.window_s = 1 s = 2000 samples
        assert msg.vector.y == pytest.approx(window.mean(), rel=1e-9) and msg.vector.z == window.max()


def test_hostile_strain_never_leaves_the_limits_and_silence_gives_zero_within_the_watchdog_time(bench):
    timeout = 0.3
    b = bench(**{"law": "linear_velocity", "linear_velocity.gain_per_s": 500.0, "transfer_time_s": 0.0,
                 "safety.watchdog_timeout_s": timeout, "safety.voltage_limit_v": 150.0,
                 "safety.slew_limit_v_per_s": 4.0e4})
    strain = np.concatenate([40.0 * np.sin(2 * np.pi * 9.0 * np.arange(200) * 5e-4), [math.nan] * 10,
                             [math.inf, -math.inf, 1e9, -1e9, 1e300] * 4, np.tile([1800.0, -1800.0], 20),
                             40.0 * np.sin(2 * np.pi * 9.0 * np.arange(100) * 5e-4)]).tolist() + [None] * 5
    volts = np.array([b.send(k, x) for k, x in enumerate(strain)])
    last_sent = time.monotonic()
    assert np.all(np.isfinite(volts)) and np.abs(volts).max() == 150.0
    assert np.abs(np.diff(np.concatenate([[0.0], volts]))).max() <= 4.0e4 * 5e-4 * (1 + 1e-12)
    invalid = [k for k, x in enumerate(strain) if x is None or not abs(x) <= 2000.0]
    assert all(abs(volts[k]) <= max(abs(volts[k - 1]) - 20.0, 0.0) + 1e-9 for k in invalid)
    assert np.all(volts[210:230] == 0.0)  # 20 invalid samples in a row: 0 V within 150 / 20 = 8 samples
    b.spin_until(lambda: any(_value(d, "invalid_samples") == str(len(invalid)) for d in b.diagnostics), 5.0)
    # Silence: the watchdog ramps the drive to 0 V at the slew limit (commands stamped after the last sample),
    # never sooner than the watchdog time (how soon after it is the watchdog's own test: test_laws.py).
    b.spin_until(lambda: b.extra_commands and b.extra_commands[-1][2] == 0.0, timeout_s=10.0)
    arrived, stamp, effort = b.extra_commands[0]
    assert stamp == (len(strain) - 1) * PERIOD_NS + 1 and arrived - last_sent >= timeout
    b.spin_until(lambda: any(_value(d, "watchdog_trips") == "1" and d.status[0].level == DiagnosticStatus.ERROR
                             for d in b.diagnostics), 5.0)
    report = [d for d in b.diagnostics if _value(d, "watchdog_trips") == "1"][-1]
    assert float(_value(report, "saturation_time_s")) > 0.0 and int(_value(report, "amplitude_limit_hits")) > 0
    assert int(_value(report, "slew_limit_hits")) > 0
    # Strain again: the law resumes, ramping from where the watchdog's ramp got (0 V) at the slew limit.
    assert abs(b.send(len(strain), 40.0)) <= 20.0
    _assert_slew(b.sequence, 20.0)


def _assert_slew(sequence, step_v):
    """No two consecutive commands -- answers and watchdog ramp alike, in publication order -- differ by more."""
    volts = np.array([0.0] + [v for _, v in sequence])
    assert np.abs(np.diff(volts)).max() <= step_v * (1 + 1e-12), np.abs(np.diff(volts)).max()


def test_a_stall_past_the_watchdog_at_a_large_command_never_steps_beyond_the_slew_limit(bench):
    # The bench holds the drive at +150 V (saturated), stops the strain stream past the watchdog time, and
    # resumes it: before, during and after the trip, consecutive commands differ by at most 20 V (slew x T).
    # (It used to step 150 V -> 0 V at the trip and then ramp from 0: 150 then 20, a 130 V step.)
    timeout = 0.3
    b = bench(**{"law": "linear_velocity", "linear_velocity.gain_per_s": 500.0, "transfer_time_s": 0.0,
                 "safety.watchdog_timeout_s": timeout, "safety.voltage_limit_v": 150.0,
                 "safety.slew_limit_v_per_s": 4.0e4})
    # A falling strain makes the velocity estimate negative: -G u' / K is a large positive command.
    ramp = [-2.0 * k for k in range(60)]
    volts = [b.send(k, x) for k, x in enumerate(ramp)]
    assert volts[-1] == 150.0
    b.spin_until(lambda: b.extra_commands and b.extra_commands[-1][2] == 0.0, timeout_s=10.0)  # the stall
    down = [v for _, _, v in b.extra_commands]
    assert down == [130.0, 110.0, 90.0, 70.0, 50.0, 30.0, 10.0, 0.0]  # one slew step per sample period
    after = [b.send(k, x) for k, x in enumerate([-120.0 - 2.0 * j for j in range(20)], start=60)]
    assert after[:6] == [20.0, 40.0, 60.0, 80.0, 100.0, 120.0]  # back up from 0 V at the slew limit
    _assert_slew(b.sequence, 20.0)
    assert b.node.core.safety.watchdog_trips == 1


def test_foreign_off_grid_stale_and_far_future_samples_are_dropped_counted_and_never_freeze_the_loop(bench):
    timeout = 0.3
    b = bench(**{"law": "linear_velocity", "safety.watchdog_timeout_s": timeout})
    for k in range(5):
        b.send(k, 1.0 + k)
    node = b.node
    rogue = [b.sample(5, 9.0, session="another-rig"),        # another graph's plant
             b.sample(0, 9.0, stamp_ns=5 * PERIOD_NS + 7),   # off the sample grid
             b.sample(2, 9.0),                               # stale
             b.sample(0, 9.0, stamp_ns=10**18)]              # far in the future (about 32 years)
    for msg in rogue:
        b.strain.publish(msg)
    answers = b.answers
    assert b.send(5, 6.0) == b.commands[5 * PERIOD_NS]  # the real next sample is answered, as the next one
    dropped = ("foreign_samples", "bad_samples", "stale_samples", "unexpected_samples")
    b.spin_until(lambda: sum(node.counters[k] for k in dropped) == 4)
    assert [node.counters[k] for k in ("foreign_samples", "bad_samples", "stale_samples", "unexpected_samples")] == [
        1, 1, 1, 1]
    assert b.answers == answers + 1 and node.core.samples == 6  # none of them was answered or stepped the law
    b.spin_until(lambda: any(_value(d, "unexpected_samples") == "1" and d.status[0].level != DiagnosticStatus.OK
                             for d in b.diagnostics), 5.0)  # (WARN; ERROR once the watchdog trips meanwhile)
    # A sample from the near future within the watchdog time is taken as the next one (a gap); the real
    # samples after it are then stale, the watchdog trips and the next real sample starts a new sequence.
    b.send(6, 6.5)
    b.strain.publish(b.sample(300, 7.0))
    b.spin_until(lambda: 300 * PERIOD_NS in b.commands)
    stale, trips = node.counters["stale_samples"], node.core.safety.watchdog_trips
    b.strain.publish(b.sample(7, 7.0))
    b.spin_until(lambda: node.counters["stale_samples"] == stale + 1)
    b.spin_until(lambda: node.core.safety.watchdog_trips == trips + 1, timeout_s=10.0)
    samples = node.core.samples
    assert b.send(8, 7.0) is not None and node.core.samples == samples + 1


def _value(diagnostics, key):
    values = {kv.key: kv.value for kv in diagnostics.status[0].values}
    return values.get(key)


def _start_controller(*args, env):
    p = subprocess.run([str(installed_executable("tail_controllers", "tail_controller")), "--ros-args", "-r",
                        "__ns:=/right_tail", *args], env=env, capture_output=True, timeout=60)
    return p.returncode, [line for line in p.stderr.decode().splitlines() if line.strip()]


@pytest.mark.parametrize("args, message", [
    (["-p", "law:=pid"], "law = 'pid' is not accepted; accepted: one of 'zero', 'linear_velocity'"),
    (["-p", "safety.voltage_limit_v:=-5.0"], "safety.voltage_limit_v = -5.0 is out of range; accepted: > 0 (V)"),
    (["-p", "ppf.gain:=strong"], "ppf.gain"),
])
def test_controller_refuses_bad_parameters_at_start_in_one_line(args, message, ros_env):
    code, lines = _start_controller(*args, env=ros_env)
    assert code == 2 and len(lines) == 1, lines
    assert message in lines[0]


def test_a_controller_started_for_another_rate_than_the_rigs_refuses_in_one_line_naming_both(ros_domain, ros_env):
    # The rig (a stand-in publishing the simulator's 2 kHz description) owns the rate; a controller told
    # 1 kHz must not run designed for the wrong rate: it refuses once it has read the description.
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    rig = Node("stand_in_rig", context=context)
    try:
        publisher = publish_rig_description(rig, describe(RIG, "rate-check"))
        executor = make_executor(context)
        executor.add_node(rig)
        process = subprocess.Popen([str(installed_executable("tail_controllers", "tail_controller")), "--ros-args",
                                    "-r", "__ns:=/right_tail", "-p", "sample_rate_hz:=1000.0"], env=ros_env,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            deadline = time.monotonic() + 120.0  # (it exits on its own once the description has arrived)
            while process.poll() is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            _, err = process.communicate(timeout=30)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
        executor.shutdown()
        rig.destroy_publisher(publisher)
    finally:
        rig.destroy_node()
        rclpy.shutdown(context=context)
    lines = [line for line in err.decode().splitlines() if line.strip() and "[INFO]" not in line]
    assert process.returncode == 2 and len(lines) == 1, (process.returncode, lines)
    assert "sample_rate_hz = 1000" in lines[0] and "samples at 2000 Hz" in lines[0] and "rate-check" in lines[0]
