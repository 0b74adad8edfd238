"""The player: record, replay, record again gives the same bag; timing, rate, clock, offset, filter, loop."""

import subprocess
import time

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from tail_bags.player import BagPlayerNode
from tail_bags.reader import iter_messages
from tail_bags.recorder import BagRecorderNode, spin_until_quiet
from tail_bags.testing import EchoController, RosContext, joint_state_bytes, string_bytes
from tail_bags.writer import BagWriter
from tail_bringup.graph import InProcessGraph
from tail_bringup.graph_spec import GraphSpec
from tail_common.errors import BagError
from tail_common.parameters import TAILS
from tail_common.ros.stamps import ns_from_stamp
from tail_common.testing import installed_executable
from tail_excitation.programs import sine_program, write_program

START_NS = 3 * 10**9  # the synthetic bag starts at 3 s of bag time


def _per_topic(bag, skip=("/parameter_events",)):
    out = {}
    for topic, t, data in iter_messages(bag):
        if topic not in skip:
            out.setdefault(topic, []).append((t, data))
    return out


def _player(ctx, bag, **params):
    overrides = [Parameter("bag", value=str(bag)), Parameter("exit_when_done", value=False)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return ctx.add(BagPlayerNode(context=ctx.context, parameter_overrides=overrides))


def test_record_replay_record_again_gives_the_same_messages_bytes_and_timestamps(ros_domain, tmp_path):
    program = tmp_path / "program.yaml"
    write_program(program, sine_program(3.0, 18.0, 0.6))
    first, second = tmp_path / "first", tmp_path / "second"
    recorder = lambda bag: lambda c: BagRecorderNode(  # noqa: E731
        context=c,
        parameter_overrides=[Parameter("output", value=str(bag)), Parameter("segment_duration_s", value=0.2)])
    with InProcessGraph(GraphSpec.from_parameters({"duration_s": 0.6, "min_strain_subscribers": 2},
                                                  {"program_file": str(program)}, {t: None for t in TAILS}),
                        domain_id=ros_domain,
                        extra=(lambda c: EchoController("right", c), lambda c: EchoController("left", c),
                               recorder(first))) as g:
        assert g.spin_until(lambda: g.plant.done, timeout_s=120)
        spin_until_quiet(g.executor, g.extra[2], 0.3, 10.0)
        g.extra[2].close()
        resends = g.plant.counters["resends"]  # (a sample re-sent on a busy machine is published, and recorded, twice)

    ctx = RosContext(ros_domain)
    try:
        rec = ctx.add(recorder(second)(ctx.context))
        player = _player(ctx, first, as_fast_as_possible=True, wait_for_subscribers=1)
        ctx.spin_until(lambda: player.done)
        spin_until_quiet(ctx.executor, rec, 0.3, 10.0)
        rec.close()
    finally:
        ctx.close()
    original, replayed = _per_topic(first), _per_topic(second)
    assert original == replayed  # the recorded /clock was replayed as such (clock: auto)
    assert len(original["/right_tail/strain"]) == 1200 + resends and "/excitation/segments" in original


def _synthetic_bag(path):
    """2 s of a 100 Hz JointState and a 10 Hz String from 3 s of bag time; no /clock."""
    writer = BagWriter(path)
    a = writer.add_topic("/a/state", "sensor_msgs/msg/JointState")
    b = writer.add_topic("/b/text", "std_msgs/msg/String")
    for k in range(200):
        writer.put(a, joint_state_bytes("right", START_NS + k * 10**7, float(k), 0.0))
        if k % 10 == 0:
            writer.put(b, string_bytes(f"text {k}"))
    writer.close()
    return list(iter_messages(path))


class _Listener(Node):
    """Receives the synthetic topics (raw) and /clock, with wall-clock arrival times."""

    def __init__(self, context):
        super().__init__("listener", context=context)
        self.got = []
        self.clock = []
        qos = QoSProfile(depth=1000)
        for topic, cls in (("/a/state", JointState), ("/b/text", String)):
            self.create_subscription(cls, topic, lambda d, topic=topic: self.got.append(
                (time.monotonic(), topic, d)), qos, raw=True)
        self.create_subscription(ClockMsg, "/clock", lambda m: self.clock.append(ns_from_stamp(m.clock)), qos)


def _play(ros_domain, bag, count, **params):
    ctx = RosContext(ros_domain)
    try:
        listener = ctx.add(_Listener(ctx.context))
        player = _player(ctx, bag, wait_for_subscribers=1, **params)
        ctx.spin_until(lambda: (player.done or player.settings.loop) and len(listener.got) >= count)
        end = time.monotonic() + 0.2
        ctx.spin_until(lambda: time.monotonic() > end)
        listener.pass_started = player.pass_started_wall_s  # the player's schedule origin (monotonic)
        return listener
    finally:
        ctx.close()


def test_playback_keeps_the_bag_timing_at_a_rate_factor_and_generates_a_clock(ros_domain, tmp_path):
    messages = _synthetic_bag(tmp_path / "bag")
    paced = _play(ros_domain, tmp_path / "bag", len(messages), rate=4.0, clock_period_s=0.05)
    assert [(topic, d) for _, topic, d in paced.got] == [(topic, d) for topic, _, d in messages]
    # Against the player's own schedule origin, not the first arrival: a first message delivered late
    # (a loaded machine) would make every later one look early.
    wall0 = paced.pass_started
    for (wall, _, _), (_, t_ns, _) in zip(paced.got, messages):
        assert wall - wall0 >= (t_ns - START_NS) * 1e-9 / 4.0 - 0.002  # never early
    assert paced.got[-1][0] - wall0 >= 0.95 * 1.99 / 4.0
    # No /clock in the bag: one is generated from bag time, every 0.05 s of it.
    assert paced.clock[0] == START_NS and paced.clock == sorted(paced.clock)
    assert {b - a for a, b in zip(paced.clock, paced.clock[1:])} == {50_000_000}
    assert paced.clock[-1] >= START_NS + 1_940_000_000

    fast = _play(ros_domain, tmp_path / "bag", len(messages), as_fast_as_possible=True, clock="off")
    assert [(topic, d) for _, topic, d in fast.got] == [(topic, d) for topic, _, d in messages]
    assert fast.got[-1][0] - fast.got[0][0] < paced.got[-1][0] - wall0
    assert fast.clock == []


def test_playback_filters_topics_starts_at_an_offset_and_loops(ros_domain, tmp_path):
    messages = _synthetic_bag(tmp_path / "bag")
    later = [(t, d) for topic, t, d in messages if topic == "/a/state" and t >= START_NS + 10**9]
    offset = _play(ros_domain, tmp_path / "bag", len(later), topics=["/a/state"], start_offset_s=1.0,
                   as_fast_as_possible=True, clock="off")
    assert [d for _, _, d in offset.got] == [d for _, d in later] and len(later) == 100
    assert {topic for _, topic, _ in offset.got} == {"/a/state"}

    looped = _play(ros_domain, tmp_path / "bag", 2 * len(later), topics=["/a/state"], start_offset_s=1.0,
                   as_fast_as_possible=True, loop=True, clock="off")
    received = [d for _, _, d in looped.got]
    assert received[: len(later)] == received[len(later): 2 * len(later)] == [d for _, d in later]


def test_a_missing_bag_or_an_unknown_topic_is_refused_with_one_line(ros_domain, ros_env, tmp_path):
    _synthetic_bag(tmp_path / "bag")
    ctx = RosContext(ros_domain)
    try:
        with pytest.raises(BagError) as err:
            _player(ctx, tmp_path / "bag", topics=["/nowhere"])
        assert "/nowhere" in str(err.value) and "\n" not in str(err.value)
    finally:
        ctx.close()
    exe = str(installed_executable("tail_bags", "bag_player"))
    proc = subprocess.run([exe, "--ros-args", "-p", f"bag:={tmp_path / 'missing'}"], env=ros_env,
                          capture_output=True, text=True, timeout=60)
    errors = [line for line in (proc.stdout + proc.stderr).splitlines() if "error" in line]
    assert proc.returncode == 2 and len(errors) == 1 and "does not exist" in errors[0]
