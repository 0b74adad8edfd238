"""Faults, hostile input and stalls in a running graph: nothing crashes, nothing exceeds the hardware, all counted.

Every wall-clock dependence here is a stall the test itself creates (a callback that blocks the whole
executor, SIGSTOP of a controller process) or a rogue node it runs; no assertion depends on how loaded the
machine is.
"""

import json
import math
import os
import signal
import time

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from tail_bringup.graph import InProcessGraph, ProcessGraph, local_collector
from tail_bringup.graph_spec import GraphSpec
from tail_common.parameters import TAILS, load_plant_parameters
from tail_common.rig_description import encode as encode_description
from tail_common.ros.collector import SampleCollector
from tail_common.ros.qos import LATCHED_QOS, LOCKSTEP_QOS
from tail_common.ros.stamps import stamp_from_ns
from tail_common.segments import SCHEMA, Segment, encode
from tail_common.session import tag_frame
from tail_common.topics import RIG_DESCRIPTION_TOPIC, SEGMENTS_TOPIC, command_topic, strain_topic
from tail_controllers.core import make_controllers
from tail_excitation.programs import load_program, program_from_mapping, write_program
from tail_model.rig import RigConfig, describe
from tail_model.simulation import simulate

PLANT = load_plant_parameters()
RIG = RigConfig()
PROGRAM = {
    "output": "shaker",
    "steps": [{"kind": "sine", "amplitude_g": 3.0, "frequency_hz": 18.0, "duration_s": 0.0, "phase_rad": 0.0}],
    "events": [{"kind": "pluck", "at_s": 0.05, "tail": "right", "strain_ue": 20.0},
               {"kind": "controller", "at_s": 0.3, "tail": "both", "enabled": True,
                "parameters": {"cubic_velocity.gain_s_per_ue2": 4.0e-4}}],
}
START = {"law": "cubic_velocity", "enabled": False}


@pytest.fixture
def program_file(tmp_path):
    path = tmp_path / "program.yaml"
    write_program(path, program_from_mapping(PROGRAM))
    return path


def _record_applied(plant):
    """Wrap the plant's rig so every voltage pair it applies is recorded, with the sample it acts after."""
    applied = []
    advance = plant.rig.advance

    def recording(voltage):
        applied.append((plant.rig.k, tuple(voltage)))
        return advance(voltage)

    plant.rig.advance = recording
    return applied


def _assert_within_hardware(applied, rig=RIG):
    v = np.array([[0.0, 0.0]] + [list(x) for _, x in applied])
    step = rig.max_pzt_slew_v_per_s * rig.sample_period_ns * 1e-9
    assert np.abs(v).max() <= rig.max_pzt_voltage_v
    assert np.abs(np.diff(v, axis=0)).max() <= step * (1 + 1e-12)


def _stall_once(node, at_ns: int, seconds: float) -> dict:
    """Make ``node``'s answer to the sample stamped ``at_ns`` take ``seconds`` (the whole process stalls)."""
    state = {"stalled": False}
    answer = node._answer

    def slow(stamp_ns, strain_ue):
        if stamp_ns == at_ns and not state["stalled"]:
            state["stalled"] = True
            time.sleep(seconds)  # (what a loaded machine does to a process: nothing of it runs)
        return answer(stamp_ns, strain_ue)

    node._answer = slow
    return state


def test_a_stall_of_the_whole_graph_process_longer_than_every_timeout_changes_no_sample(program_file, ros_domain):
    # The right controller's answer to sample 700 takes 3 s, and nothing else in the process runs meanwhile
    # (one executor): three times the plant's command timeout and the controllers' watchdog time. When the
    # process runs again, neither the plant nor a controller may take the stall for a dead peer (a false
    # command timeout was one of the five load failures): the run stays valid and bit-identical to the
    # ROS-free simulation. (Which of the plant's check and the answer the executor takes first is its own
    # business; test_the_plants_command_timeout_does_not_count_a_stall_of_its_own_process drives the check
    # with an explicit clock.)
    duration = 1.0
    cores = make_controllers(PLANT, RIG, START)
    ref = simulate(PLANT, RIG, load_program(program_file), duration, cores)
    spec = GraphSpec.from_parameters({"duration_s": duration}, {"program_file": str(program_file)},
                                     {t: START for t in TAILS})
    with InProcessGraph(spec, extra=(lambda c: SampleCollector(context=c),), domain_id=ros_domain) as g:
        stall = _stall_once(g.controllers["right"], 700 * RIG.sample_period_ns, 3.0)
        assert g.spin_until(lambda: g.plant.done, timeout_s=120)
        collector = g.extra[0]
        g.spin_until(lambda: all(len(collector._command[t]) >= 2000 for t in TAILS), timeout_s=5,
                     stop_when_done=False)
        record = collector.record()
        assert stall["stalled"]
        plant = g.plant
        assert plant.invalid_reason is None
        assert plant.counters["command_timeouts_right"] == plant.counters["command_timeouts_left"] == 0
        assert plant.counters["excitation_timeouts"] == 0
        for node in g.controllers.values():
            assert node.core.safety.watchdog_trips == 0 and node.counters["segment_wait_timeouts"] == 0
    assert np.array_equal(record.strain_ue, ref.strain_ue)
    assert np.array_equal(record.voltage_v, ref.voltage_v)


class _Rogue(Node):
    """Publishes malformed, foreign and out-of-limit traffic into a running graph, from its own node."""

    def __init__(self, context, plant_getter):
        super().__init__("rogue", context=context)
        self._plant = plant_getter
        self.segments = self.create_publisher(String, SEGMENTS_TOPIC, LATCHED_QOS)
        self.descriptions = self.create_publisher(String, RIG_DESCRIPTION_TOPIC, LATCHED_QOS)
        self.commands = {t: self.create_publisher(JointState, command_topic(t), LOCKSTEP_QOS) for t in TAILS}
        self.strain = {t: self.create_publisher(JointState, strain_topic(t), LOCKSTEP_QOS) for t in TAILS}
        self.rounds = 0
        self.create_timer(0.02, self._attack, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _attack(self):
        plant = self._plant()
        if plant is None or plant.state != "running" or self.rounds >= 40:
            return
        self.rounds += 1
        session, t_ns = plant.session_id, plant.rig.t_ns
        deep = "[" * 200_000 + "]" * 200_000
        bad = [deep, "{not json", json.dumps({"schema": SCHEMA, "index": "one"}), "x" * 10,
               json.dumps({"schema": SCHEMA, "index": 2**70, "start_ns": 0, "end_ns": -1, "output": "shaker",
                           "waveform": "zero"}),
               json.dumps({"schema": SCHEMA, "index": 1, "start_ns": 0, "end_ns": -1, "output": "shaker",
                           "waveform": "sine", "amplitude_g": 1e308, "frequency_hz": "18",
                           "events": [{"kind": "hammer", "t_ns": 0, "tail": "both", "duration_s": 0.0}]})]
        for text in bad:
            self.segments.publish(String(data=text))
        # A well-formed segment with the next index, of another session: would have taken the rig over.
        nxt = Segment(index=plant.rig._next_index, start_ns=t_ns, end_ns=-1,
                      output="shaker", waveform="sine", amplitude_g=9.9, frequency_hz=18.0,
                      session_id="another-rig")
        self.segments.publish(String(data=encode(nxt)))
        self.descriptions.publish(String(data=encode_description(describe(RIG, "another-rig", "rogue", 1))))
        for tail in TAILS:
            for frame, volts in ((tag_frame(f"{tail}_tail_pzt", "another-rig"), 3000.0),   # foreign session
                                 (f"{tail}_tail_pzt", 3000.0),                             # no session
                                 (tag_frame(f"{tail}_tail_pzt", session), math.nan),       # not a number
                                 (tag_frame(f"{tail}_tail_pzt", session), 3000.0)):        # beyond the hardware
                msg = JointState(name=[f"{tail}_tail"], effort=[volts])
                msg.header.stamp = stamp_from_ns(t_ns)
                msg.header.frame_id = frame
                self.commands[tail].publish(msg)
            # Future-stamped strain of the graph's own session (1e9 s ahead): must not freeze the controller.
            msg = JointState(name=[f"{tail}_tail"], position=[500.0], effort=[0.0])
            msg.header.stamp = stamp_from_ns(t_ns + 10**18)
            msg.header.frame_id = tag_frame(f"{tail}_tail_gage", session)
            self.strain[tail].publish(msg)


def test_a_rogue_node_crashes_nothing_never_drives_beyond_the_hardware_and_every_message_is_counted(
        program_file, ros_domain):
    holder = {"plant": None}
    spec = GraphSpec.from_parameters({"duration_s": 2.0}, {"program_file": str(program_file)},
                                     {t: {"law": "cubic_velocity"} for t in TAILS})
    with InProcessGraph(spec, extra=(lambda c: _Rogue(c, lambda: holder["plant"]),), domain_id=ros_domain) as g:
        holder["plant"] = g.plant
        applied = _record_applied(g.plant)
        assert g.spin_until(lambda: g.plant.done, timeout_s=180)  # (spin_once raises any node's fatal error)
        rogue = g.extra[0]
        g.spin_until(lambda: False, timeout_s=1.0, stop_when_done=False)  # the rogue's last messages arrive
        plant, controllers = g.plant, g.controllers
        assert rogue.rounds > 0 and plant.fault is None and plant.rig.k == 4000
        assert all(getattr(n, "fatal_error", None) is None for n in g.nodes)
        c = plant.counters
        assert c["bad_segments"] > 0 and c["foreign_segments"] > 0 and c["foreign_rigs"] > 0
        assert c["foreign_commands"] > 0 and c["bad_commands"] > 0
        limited = plant.limiter.counts(TAILS)
        # A 3000 V command of the right session at the current stamp, when it came first, was clipped and
        # slew-limited -- and the controller's own answer to the same sample then made the run invalid.
        assert c["conflicting_commands"] > 0 or any(v for k, v in limited.items() if k.startswith("clipped"))
        for node in controllers.values():
            assert node.counters["bad_segments"] > 0 and node.counters["foreign_segments"] > 0
            assert node.counters["unexpected_samples"] > 0 and node.counters["bad_rig_descriptions"] > 0
            assert node.core.samples >= 3990  # the future-stamped samples froze nothing
        assert plant.rig.limited_segments == 0  # the foreign 9.9 g segment never reached the rig
    _assert_within_hardware(applied)


def test_a_second_rig_on_the_domain_refuses_to_start_or_is_ignored_and_the_first_run_is_untouched(
        program_file, ros_domain, ros_env, tmp_path):
    # A second graph started on the domain of a running one: its plant refuses to start once it sees the
    # first rig's (older) description -- or, if it started before discovery showed it the other one, both
    # run and each ignores the other's traffic (session ids; the other's description counted once it is
    # seen). Either way the first run stays valid and bit-identical to the ROS-free simulation.
    duration = 1.0
    ref = simulate(PLANT, RIG, load_program(program_file), duration, make_controllers(PLANT, RIG, START))
    spec = GraphSpec.from_parameters({"duration_s": duration}, {"program_file": str(program_file)},
                                     {t: START for t in TAILS}).with_session()
    session = spec.plant.session_id
    with InProcessGraph(spec, extra=(lambda c: SampleCollector(context=c, session_id=session),),
                        domain_id=ros_domain) as first:
        assert first.spin_until(lambda: first.plant.rig.k >= 200, timeout_s=60)
        # The second graph is another user's: its own processes (two graphs' executors in one thread do not mix).
        other = GraphSpec.from_parameters({"duration_s": duration, "shutdown_when_done": True},
                                          {"program_file": str(program_file)}, {t: START for t in TAILS})
        with ProcessGraph(other, env=ros_env, log_dir=str(tmp_path)) as second:
            plant_b = second.processes["plant_simulator"]
            deadline = time.monotonic() + 120
            while not (first.plant.done and plant_b.poll() is not None) and time.monotonic() < deadline:
                first.spin_once()
            assert first.plant.done and plant_b.poll() is not None
            log = (tmp_path / "plant_simulator.log").read_text()
            refused = plant_b.returncode == 2
            if refused:  # refused to start: it saw the first rig, which started before it
                assert f"another rig is on this ROS domain (plant_simulator, session {session})" in log
                assert "another ROS_DOMAIN_ID" in log and "run complete" not in log
            else:
                # It started before discovery showed it the first rig: it ran, ignoring the first's traffic.
                # Its own run may be invalid (exit 4, said in its log): its start-up wait counts publishers on the
                # command topics, and the first graph's controllers publish there too.
                # Whether it also saw the first rig's description before its 1 s run ended depends on how fast
                # discovery matched the latched topic (not bounded in time: seen both ways here); the traffic of
                # the two is kept apart by the session ids either way, which is what the first run shows below.
                assert plant_b.returncode in (0, 4), log
        collector = first.extra[0]
        first.spin_until(lambda: all(len(collector._command[t]) >= 2000 for t in TAILS), timeout_s=5,
                         stop_when_done=False)
        record = collector.record()
        plant = first.plant
        assert plant.invalid_reason is None
        if not refused:
            # Both ran and the first graph, which outlived the second, saw its description: counted.
            assert plant.counters["foreign_rigs"] >= 1
            assert all(n.counters["bad_rig_descriptions"] >= 1 for n in first.controllers.values())
    assert np.array_equal(record.strain_ue, ref.strain_ue) and np.array_equal(record.voltage_v, ref.voltage_v)


class _Clock:
    """An explicit monotonic clock (s) that only the test moves."""

    def __init__(self, t: float = 1000.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_the_plants_command_timeout_does_not_count_a_stall_of_its_own_process(ros_domain):
    # The plant's supervision driven by hand with an explicit clock: sample 0 is out and both controllers
    # are awaited. Checked every 62.5 ms, the command timeout (1 s) fires at exactly 1 s of silence; a check
    # that comes 5 s late (the plant's process was stalled) counts only 0.25 s, and is counted as a stall.
    import rclpy

    from tail_plant_sim.plant_node import PlantSimulatorNode

    def run(stall_at_s, answered_before=True):
        clock = _Clock()
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=ros_domain)
        try:
            plant = PlantSimulatorNode(context=context, wall_clock=clock, parameter_overrides=[
                rclpy.parameter.Parameter("wait_for_excitation", value=False),
                rclpy.parameter.Parameter("duration_s", value=0.01)])  # (after the timeout it runs free: 20 samples)
            plant._present = {t: True for t in TAILS}  # (as if both controllers were matched)
            if answered_before:  # (as if both had answered once: a first answer waits the start-up timeout)
                plant._last_answered_ns = {t: 0 for t in TAILS}
            plant.state = "running"
            plant._started_wall = clock()
            plant.rig.hold_excitation()
            plant._advance_ready()  # publishes sample 0 and waits for both answers
            t0, fired = clock.t, None
            for i in range(1, 400):  # (steps of 1/16 s: exact in binary, so the expected instants are exact)
                clock.t = t0 + 0.0625 * i + (5.0 if stall_at_s is not None and 0.0625 * i > stall_at_s else 0.0)
                plant._watchdog()
                if plant.counters["command_timeouts_right"]:
                    fired = round(clock.t - t0, 9)
                    break
            return fired, plant._wait.stalls, plant.invalid_reason
        finally:
            plant.destroy_node()
            rclpy.shutdown(context=context)

    fired, stalls, invalid = run(None)
    assert fired == 1.0 and stalls == 0 and "did not answer within 1 s" in invalid
    fired, stalls, invalid = run(0.5)
    # 0.5 s of timely checks, the 5.0625 s gap counted as 0.25 s, then 0.25 s more: 1 s of silence at 5.8125 s.
    assert fired == 5.8125 and stalls == 1 and "did not answer within 1 s" in invalid
    # A controller's first answer is part of the start-up (its reader may still be matching the plant's writer on
    # a loaded machine): it gets startup_timeout_s (10 s), not the 1 s command timeout.
    fired, stalls, invalid = run(None, answered_before=False)
    assert fired == 10.0 and stalls == 0 and "did not answer within 10 s" in invalid


def test_a_controller_process_stalled_past_the_command_timeout_makes_the_lockstep_run_invalid(
        program_file, ros_domain, ros_env, tmp_path):
    # SIGSTOP of one controller's process for 2.5 s (the plant's timeout is 1 s): the plant times it out,
    # ramps its tail to 0 V, marks the run invalid -- in its log and with exit code 4 -- and never reports
    # a "done" that silently differs from the deterministic run.
    plant = {"duration_s": 5.0, "shutdown_when_done": True}
    spec = GraphSpec.from_parameters(plant, {"program_file": str(program_file)}, {t: START for t in TAILS})
    with local_collector(ros_domain) as (collector, executor):
        with ProcessGraph(spec, env=ros_env, log_dir=str(tmp_path)) as g:
            deadline = time.monotonic() + 90
            while len(collector._strain["right"]) < 200:  # the lockstep is running
                assert time.monotonic() < deadline and g.processes["plant_simulator"].poll() is None
                executor.spin_once(timeout_sec=0.05)
            victim = g.processes["left_controller"]
            os.kill(victim.pid, signal.SIGSTOP)
            try:
                time.sleep(2.5)
            finally:
                os.kill(victim.pid, signal.SIGCONT)
            assert g.spin_until_plant_exits(executor, timeout_s=90) == 4
    text = (tmp_path / "plant_simulator.log").read_text()
    assert "left controller did not answer sample" in text and "the lockstep run is INVALID" in text


def test_every_callback_takes_any_message_without_an_exception(ros_domain):
    # Property-based (hypothesis): the plant's and a controller's topic callbacks, called directly with any
    # content a message of their type can carry -- any text, stamps, frames, NaN/inf, empty or long arrays --
    # and with any bytes (the sample and command callbacks take serialized messages), never raise; what they
    # cannot use they drop and count.
    import rclpy
    from hypothesis import HealthCheck, given, settings, strategies as st
    from rclpy.serialization import serialize_message

    from tail_controllers.controller_node import TailControllerNode
    from tail_plant_sim.plant_node import PlantSimulatorNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    nodes = []
    try:
        plant = PlantSimulatorNode(context=context)
        controller = TailControllerNode(context=context, namespace="/right_tail")
        nodes += [plant, controller]
        controller._on_rig_description(plant.description, None)
        assert controller.core is not None
        frames = st.sampled_from(["", "x", tag_frame("right_tail_gage", plant.session_id),
                                  tag_frame("right_tail_pzt", plant.session_id), "a@b@c"]) | st.text(max_size=20)
        floats = st.floats(allow_nan=True, allow_infinity=True)
        joint_states = st.builds(
            lambda sec, nsec, frame, position, effort: _joint_state(sec, nsec, frame, position, effort),
            st.integers(-2**31, 2**31 - 1), st.integers(0, 999_999_999), frames,
            st.lists(floats, max_size=3), st.lists(floats, max_size=3))
        texts = st.text(max_size=200) | st.sampled_from(["", "{}", "[" * 5000, json.dumps({"schema": "x"})])

        # A serialized message as it is, cut short, or with bytes flipped; or any bytes at all.
        messages = st.builds(lambda msg, cut, flips: _damaged(serialize_message(msg), cut, flips), joint_states,
                             st.none() | st.integers(0, 200), st.lists(st.integers(0, 10**6), max_size=3))
        datas = messages | st.binary(max_size=300)

        @settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
        @given(datas, texts, st.sampled_from(TAILS))
        def check(data, text, tail):
            plant._on_command(tail, data)
            plant._on_segment(String(data=text))
            controller._on_strain(data)
            controller._on_segment(String(data=text))

        check()
        assert plant.fault is None and controller.fatal_error is None
        assert plant.counters["bad_segments"] > 0 and controller.counters["bad_segments"] > 0
        assert plant.counters["foreign_commands"] + plant.counters["bad_commands"] > 0
        assert controller.counters["foreign_samples"] > 0
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def _damaged(data: bytes, cut, flips) -> bytes:
    data = bytearray(data if cut is None else data[:cut])
    for at in flips:
        if data:
            data[at % len(data)] ^= 0xFF
    return bytes(data)


def _joint_state(sec, nsec, frame, position, effort):
    msg = JointState(name=["right_tail"], position=position, effort=effort)
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = sec, nsec, frame
    return msg
