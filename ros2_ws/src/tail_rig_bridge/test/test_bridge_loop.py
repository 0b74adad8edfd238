"""Bridge core + emulated target over UDP on 127.0.0.1, on an explicit clock: order, safety, the wire."""

import itertools
import math
import select

import pytest

from tail_common.parameters import TAILS
from tail_rig_bridge import protocol
from tail_rig_bridge.bridge_core import BridgeSettings
from tail_rig_bridge.emulated_target import NetworkConfig, TargetConfig, run
from tail_rig_bridge.testing import Loop

QUIET = TargetConfig(strain_noise_rms_v=0.0, accelerometer_noise_rms_g=0.0)


@pytest.fixture
def loops():
    made = []

    def make(**kwargs):
        loop = Loop(**kwargs)
        made.append(loop)
        return loop

    yield make
    for loop in made:
        loop.close()


def _connected(loop, n=5):
    loop.step(n)
    assert loop.bridge.connected and loop.published
    return loop


def _wire_checks(loop):
    """Every value on the wire within the hardware limit, and per tail the slew step between successive samples."""
    cal = loop.calibration
    step = cal.max_pzt_slew_v_per_s * cal.sample_period_ns * 1e-9
    by_tail = {i: {} for i in range(2)}
    for counter, status, *volts in loop.target.wire:
        for i, bit in enumerate(protocol.VALID_BITS):
            if status & bit:
                assert abs(volts[i]) <= cal.max_pzt_voltage_v * (1 + 1e-6)
                by_tail[i].setdefault(counter, volts[i])
    for values in by_tail.values():
        ks = sorted(values)
        for a, b in zip(ks, ks[1:]):
            if b == a + 1:
                assert abs(values[b] - values[a]) <= step * (1 + 1e-5) + 1e-4, (a, values[a], values[b])
    return by_tail


def test_disarmed_the_target_gets_0_v_and_the_armed_bit_clear(loops):
    loop = _connected(loops(target_config=QUIET, answer=lambda s: {t: 150.0 for t in TAILS}))
    loop.step(20)
    assert loop.target.wire and all(status & protocol.ARMED == 0 and (right, left) == (0.0, 0.0)
                                    for _, status, right, left in loop.target.wire)
    assert loop.target.output_v == [0.0, 0.0] and loop.bridge.counters["commands_while_disarmed"] > 0


def test_armed_commands_reach_the_sample_they_answer_and_time_is_the_targets_counter(loops):
    loop = _connected(loops(target_config=QUIET, answer=lambda s: {"right": 1e-3 * s.k, "left": -2e-3 * s.k}))
    assert loop.bridge.arm()[0]
    loop.step(100)
    period = loop.calibration.sample_period_ns
    ks = [s.k for s in loop.published]
    assert ks == list(range(len(ks))) and all(s.t_ns == s.k * period for s in loop.published)
    # what the target applied over [t_k, t_k+1) is the answer to sample k (float32 on the wire)
    armed_from = next(k for k, *_ in loop.target.applied if loop.target.wire and k > 10)
    for k, right, left in loop.target.applied:
        if k >= armed_from:
            assert right == pytest.approx(1e-3 * k, abs=1e-5) and left == pytest.approx(-2e-3 * k, abs=1e-5)
    assert loop.target.counters["late_commands_right"] == 0 and loop.bridge.counters["target_late_samples"] == 0


def test_loss_duplicates_and_reordering_never_publish_a_sample_twice_or_out_of_order(loops):
    net = NetworkConfig(loss=0.01, duplicate=0.01, reorder=0.01, reorder_delay_s=0.0015, seed=3)

    def f(k):
        return 0.01 * (k % 97)

    loop = _connected(loops(target_config=TargetConfig(network=net), answer=lambda s: {t: f(s.k) for t in TAILS}))
    assert loop.bridge.arm()[0]
    loop.step(4000)
    ks = [s.k for s in loop.published]
    assert all(b > a for a, b in zip(ks, ks[1:])), "published twice or out of order"
    c = loop.bridge.counters
    # every sample up to the newest is published or counted lost; duplicates and late ones are dropped, counted
    assert len(ks) + c["lost_samples"] == ks[-1] + 1
    assert c["lost_samples"] > 0 and c["duplicate_samples"] > 0 and c["reordered_samples"] > 0
    assert c["lost_samples"] <= loop.target._to_bridge.lost + loop.target._to_bridge.reordered
    # a command is applied only to the sample it answers: over [t_k, t_k+1) the target holds f(k), or --
    # when that command was lost or late (counted) -- what it held before
    late = held = 0
    previous = None
    for k, right, _left in loop.target.applied[20:]:
        if right != pytest.approx(f(k), abs=1e-5):
            assert right == previous, (k, right, previous)
            held += 1
        previous = right
    late = loop.target.counters["late_commands_right"]
    assert held > 0 and held <= late
    assert loop.target.counters["future_commands"] == 0


def test_each_gap_is_one_event_with_its_range_and_the_gaps_are_the_networks_losses(loops):
    from tail_rig_bridge.bridge_node import GAP_STATUS_NAME, gap_status

    net = NetworkConfig(loss=0.02, seed=5)  # (loss only: every hole in the published samples is a lost datagram)
    loop = _connected(loops(target_config=TargetConfig(network=net)))
    loop.step(3000)
    ks = [s.k for s in loop.published]
    holes = [(a + 1, b - a - 1) for a, b in zip(ks, ks[1:]) if b > a + 1]
    assert len(holes) > 20 and any(count > 1 for _, count in holes)  # (adjacent losses: one gap, count 2)
    assert list(loop.bridge.gaps) == holes
    c = loop.bridge.counters
    assert c["gaps"] == len(holes) and c["lost_samples"] == sum(count for _, count in holes)
    # independently, what the emulated network lost on the way to the bridge (a trailing loss is no gap yet)
    assert c["lost_samples"] + (loop.target.k - ks[-1]) == loop.target._to_bridge.lost
    events = [(level, text) for level, text in loop.bridge.events if text.startswith("lost ")]
    assert events == [("warn", f"lost {n} sample(s) from sample {k} (gap {k}-{k + n - 1})") for k, n in holes]
    first, count = holes[0]
    status = gap_status(first, count, loop.calibration.sample_period_ns)
    values = {v.key: v.value for v in status.values}
    assert status.name == GAP_STATUS_NAME and status.level == status.WARN and events[0][1] == status.message
    assert values == {"first_missing_sample": str(first), "missing_samples": str(count),
                      "first_missing_t_ns": str(first * loop.calibration.sample_period_ns)}


def test_hostile_commands_never_exceed_the_hardware_limit_or_slew_at_the_wire(loops):
    hostile = [math.nan, math.inf, -math.inf, 1e9, -1e9, 250.0, -1e30]

    def answer(sample):
        return {"right": hostile[sample.k % len(hostile)], "left": 1e9 if sample.k % 50 < 25 else -1e9}

    loop = _connected(loops(target_config=QUIET, answer=answer))
    assert loop.bridge.arm()[0]
    loop.step(600)
    by_tail = _wire_checks(loop)
    assert max(abs(v) for v in by_tail[1].values()) == pytest.approx(loop.calibration.max_pzt_voltage_v, rel=1e-6)
    counts = loop.bridge.limiter.counts(TAILS)
    assert counts["invalid_commands_right"] > 0 and counts["clipped_commands_left"] > 0
    assert counts["slew_limited_commands_left"] > 0


def test_a_limit_raised_at_run_time_above_the_calibration_changes_nothing_at_the_wire(loops):
    from tail_common.actuator_limits import check_within_limits
    from tail_common.errors import ConfigError

    loop = _connected(loops(target_config=QUIET, answer=lambda s: {t: 400.0 for t in TAILS}))
    cal = loop.calibration
    with pytest.raises(ConfigError, match="exceeds the rig's hardware limit"):
        check_within_limits(400.0, 1e5, cal.max_pzt_voltage_v, cal.max_pzt_slew_v_per_s, "controller")
    assert loop.bridge.arm()[0]
    loop.step(300)
    by_tail = _wire_checks(loop)
    assert max(by_tail[0].values()) == pytest.approx(cal.max_pzt_voltage_v, rel=1e-6)


def test_a_dead_controller_ramps_its_tail_to_0_v_within_the_watchdog_count(loops):
    alive = {"left": True}
    settings = BridgeSettings(watchdog_samples=50)

    def answer(sample):
        out = {"right": 100.0}
        if alive["left"]:
            out["left"] = 100.0
        return out

    loop = _connected(loops(target_config=QUIET, settings=settings, answer=answer))
    loop.bridge.arm()
    loop.step(200)
    assert loop.target.output_v == pytest.approx([100.0, 100.0], abs=1e-4)
    alive["left"] = False
    killed_at = loop.published[-1].k
    cal = loop.calibration
    ramp = int(math.ceil(100.0 / (cal.max_pzt_slew_v_per_s * cal.sample_period_ns * 1e-9)))
    loop.step(50 + ramp + 5)
    assert loop.target.output_v[1] == 0.0 and loop.target.output_v[0] == pytest.approx(100.0, abs=1e-4)
    zero_at = next(k for k, _, left in loop.target.applied if k > killed_at and left == 0.0)
    assert zero_at - killed_at <= settings.watchdog_samples + ramp + 2
    assert loop.bridge.counters["watchdog_left"] == 1 and loop.bridge.counters["watchdog_right"] == 0
    _wire_checks(loop)
    assert any("left controller" in text for _, text in loop.bridge.events)


def test_the_realtime_account_is_of_the_controllers_commands_while_armed(loops):
    # Disarmed, the bridge answers every sample itself with 0 V at once: that says nothing of the loop.
    alive = {"left": True}
    loop = _connected(loops(target_config=QUIET, settings=BridgeSettings(watchdog_samples=20),
                            answer=lambda s: {t: 1.0 for t in TAILS if t == "right" or alive["left"]}))
    loop.step(100)
    account = loop.bridge.account
    assert account.samples == 0 and account.histogram.count == 0
    loop.bridge.arm()
    armed_at = loop.published[-1].k
    loop.step(100)
    closed = loop.published[-1].k - armed_at - 1  # (the newest sample's deadline is still to come)
    assert account.samples == closed and account.late == {"right": 0, "left": 0}
    alive["left"] = False  # the left controller dies: its watchdog's own answers do not count as its commands
    loop.step(100)
    assert loop.bridge.counters["watchdog_left"] == 1
    assert account.late["left"] == 100 - 1 and account.late["right"] == 0  # (the newest: its deadline to come)
    loop.bridge.estop("test")  # the e-stop ramp and after: not the controllers' loop either
    loop.step(50)
    counted = account.samples
    loop.step(50)
    assert not loop.bridge.armed and account.samples == counted


def test_estop_ramps_to_zero_then_disarms_and_rearming_is_explicit(loops):
    loop = _connected(loops(target_config=QUIET, answer=lambda s: {t: -120.0 for t in TAILS}))
    loop.bridge.arm()
    loop.step(100)
    assert loop.target.output_v == pytest.approx([-120.0, -120.0], abs=1e-4)
    loop.bridge.estop("test")
    loop.step(100)
    assert not loop.bridge.armed and loop.target.output_v == [0.0, 0.0]
    _wire_checks(loop)
    loop.step(50)
    assert loop.target.output_v == [0.0, 0.0]
    assert loop.bridge.arm()[0]
    loop.step(100)
    assert loop.target.output_v == pytest.approx([-120.0, -120.0], abs=1e-4)


def test_target_loss_disarms_reports_and_a_restarted_target_needs_an_explicit_rearm(loops):
    settings = BridgeSettings(target_timeout_s=0.05)
    loop = _connected(loops(target_config=QUIET, settings=settings, answer=lambda s: {t: 50.0 for t in TAILS}))
    loop.bridge.arm()
    loop.step(100)
    last = loop.published[-1].k
    loop.kill_target()
    loop.step(99)  # 49.5 ms of silence
    assert loop.bridge.armed and loop.bridge.connected
    loop.step(2)
    assert not loop.bridge.armed and not loop.bridge.connected
    assert "target lost" in loop.bridge.error and "\n" not in loop.bridge.error
    assert not loop.bridge.arm()[0]
    loop.restart_target()
    loop.step(400)  # (the bridge says HELLO every hello_period_s = 0.2 s)
    assert loop.bridge.connected and not loop.bridge.armed
    assert loop.target.output_v == [0.0, 0.0]
    ks = [s.k for s in loop.published]
    assert all(b > a for a, b in zip(ks, ks[1:])) and ks[-1] > last  # time continues, never backwards
    assert loop.bridge.arm()[0]
    loop.step(20)
    assert loop.target.output_v == pytest.approx([50.0, 50.0], abs=1e-4)


def test_a_foreign_session_target_is_refused_and_nothing_is_armed(loops):
    loop = loops(target_config=QUIET, session_id="smine")
    loop.target.session, loop.target.start_ns = protocol.session_hash("stheirs"), loop.now_ns
    loop.target.peer = loop.bridge_sock.getsockname()
    loop.step(10)
    assert not loop.published and not loop.bridge.connected
    assert loop.bridge.counters["refused_session"] >= 9
    assert not loop.bridge.arm()[0] and not loop.bridge.armed
    (level, text), = [e for e in loop.bridge.events if "session" in e[1]]
    assert "\n" not in text and "another graph" in text


def test_the_run_ends_at_its_duration_ramps_to_zero_disarms_and_publishes_nothing_after(loops):
    n = 400
    loop = _connected(loops(target_config=QUIET, settings=BridgeSettings(duration_s=n * 0.0005),
                            answer=lambda s: {t: 100.0 for t in TAILS}))
    assert loop.bridge.arm()[0]
    loop.step(n + 200)
    assert loop.bridge.done and not loop.bridge.armed and loop.bridge.summary()["state"] == "done"
    assert [s.k for s in loop.published][-1] == n - 1 and len({s.k for s in loop.published}) == len(loop.published)
    assert loop.target.output_v == [0.0, 0.0] and not loop.target.armed
    by_tail = _wire_checks(loop)  # (the end ramp at the slew limit, never a step)
    assert max(by_tail[0]) > n  # the bridge kept answering past the end, with 0 V
    assert not loop.bridge.arm()[0]


def test_hello_waits_for_the_programs_segments_when_told(loops):
    loop = loops(target_config=QUIET, settings=BridgeSettings(hello_after_segments=1))
    loop.step(50)
    assert not loop.bridge.connected and loop.bridge.counters["hellos"] == 0 and loop.target.k == -1


def test_the_first_hello_waits_for_the_graph_so_the_first_published_sample_is_sample_0(loops):
    loop = loops(target_config=QUIET, settings=BridgeSettings(startup_timeout_s=10.0))
    loop.graph_missing = "1 subscriber(s) of /right_tail/strain"
    loop.step(2000)  # (1 s of the explicit clock, below the start-up timeout)
    assert not loop.bridge.connected and loop.bridge.counters["hellos"] == 0 and loop.target.k == -1
    loop.graph_missing = ""
    loop.step(20)
    assert loop.bridge.connected and loop.published[0].k == 0 and loop.published[0].t_ns == 0
    assert not [text for level, text in loop.bridge.events if level == "warn"]
    # a reconnection after a loss does not wait for the graph: the run is under way
    loop.cut_link()
    loop.step(round(loop.bridge.settings.target_timeout_s * 2000) + 10)
    assert not loop.bridge.connected
    loop.graph_missing = "the right controller"
    hellos = loop.bridge.counters["hellos"]
    loop.restore_link()
    loop.step(round(loop.bridge.settings.hello_period_s * 2000) + 10)
    assert loop.bridge.connected and loop.bridge.counters["hellos"] >= hellos


def test_after_the_startup_timeout_the_run_starts_with_a_warning_naming_what_is_missing(loops):
    loop = loops(target_config=QUIET, settings=BridgeSettings(startup_timeout_s=0.5, hello_after_segments=1))
    loop.graph_missing = "the left controller"
    loop.step(999)  # (just below 0.5 s of the explicit clock from the first poll)
    assert loop.bridge.counters["hellos"] == 0
    loop.step(20)
    assert loop.bridge.connected and loop.published[0].k == 0
    warnings = [text for level, text in loop.bridge.events if level == "warn"]
    assert warnings == ["starting the run without the left controller and 1 excitation segment(s) after 0.5 s "
                        "(startup_timeout_s)"]


def test_an_emulator_whose_bridge_went_silent_stops_by_itself():
    # Explicit clock: 1 ms per look. Bound by a HELLO, then nothing: run() returns once the silence exceeds
    # the limit, not before. (An emulator never bound has heard nothing and keeps waiting for its bridge.)
    loop = Loop()
    try:
        assert loop.target.last_heard_ns is None
        loop.bridge_sock.sendto(protocol.encode_hello(loop.bridge.session), loop.target_sock.getsockname())
        assert select.select([loop.target_sock], [], [], 5.0)[0]  # (on its way over loopback: a bound)
        clock = itertools.count(10**12, 1_000_000)
        why = run(loop.target, clock=lambda: next(clock), exit_after_silence_s=0.2)
        assert why == "nothing from the bridge for 0.2 s: stopping"
        stopped_ns = next(clock)
        assert loop.target.k > 0  # (it sampled while it waited)
        assert 0.2 < (stopped_ns - loop.target.last_heard_ns) * 1e-9 < 0.2 + 0.01
    finally:
        loop.close()


def test_a_target_back_from_a_link_outage_counting_on_leaves_a_gap_and_no_relabelled_samples(loops):
    """Its samples keep their counter's time: the outage is a gap, not the samples after the newest published."""
    settings = BridgeSettings(target_timeout_s=0.05)
    loop = _connected(loops(target_config=QUIET, settings=settings))
    loop.step(100)
    last = loop.published[-1]
    loop.cut_link()
    loop.step(300)  # 150 ms: beyond the timeout, the target counting on
    assert not loop.bridge.connected and "target lost" in loop.bridge.error
    loop.restore_link()
    loop.step(20)
    assert loop.bridge.connected
    after = [s for s in loop.published if s.k > last.k]
    assert after and after[0].k == last.k + 301  # (the 300 samples sent while the link was down, and this one)
    assert loop.bridge.gaps[-1] == (last.k + 1, 300) and loop.bridge.counters["lost_samples"] == 300
    # Each sample carries its own counter's time: the target's stamp of it, the one the simulation gives.
    assert all(s.k * loop.calibration.sample_period_ns == s.t_ns for s in after)
    ks = [s.k for s in loop.published]
    assert all(b > a for a, b in zip(ks, ks[1:]))


def test_samples_after_the_end_of_the_run_keep_the_target_connected(loops):
    settings = BridgeSettings(target_timeout_s=0.05, duration_s=0.05)
    loop = _connected(loops(target_config=QUIET, settings=settings))
    loop.step(400)  # 200 ms past the 50 ms run
    assert loop.bridge.done and loop.bridge.connected
    assert loop.bridge.counters["target_losses"] == 0 and loop.bridge.error is None
