"""The per-tail controller core: program events, run-time parameters, bumpless transfer, hostile input."""

import dataclasses
import math
import types

import numpy as np
import pytest
import yaml

from tail_common.errors import ConfigError
from tail_common.parameters import load_plant_parameters
from tail_common.segments import decode, encode
from tail_controllers.core import TailControllerCore, make_controllers
from tail_controllers.settings import (
    ControllerSettings,
    default_settings,
    default_setup,
    setup_with_parameters,
    with_parameters,
)
from tail_excitation.programs import load_program, program_from_mapping, write_program
from tail_model.rig import RigConfig

PLANT = load_plant_parameters()
RIG = RigConfig()
PERIOD_NS = 500_000
H = 0.0005


def _core(tail="right", setup=None, **changes):
    return make_controllers(PLANT, RIG, changes, setup, tails=(tail,))[tail]


def _program(events, output="shaker"):
    return program_from_mapping({"output": output, "steps": [{"kind": "sine", "amplitude_g": 1.0,
                                                              "frequency_hz": 18.0, "duration_s": 1.0}],
                                 "events": events})


def test_program_controller_events_parse_expand_per_tail_and_round_trip(tmp_path):
    p = _program([{"kind": "controller", "at_s": 0.25, "tail": "both", "enabled": True,
                   "parameters": {"law": "cubic_velocity", "cubic_velocity.gain_s_per_ue2": 2.0e-4}},
                  {"kind": "controller", "at_s": 0.5, "tail": "left", "enabled": False}])
    events = [e for s in p.segments() for e in s.events]
    assert [(e.tail, e.t_ns, e.enabled) for e in events] == [("right", 250_000_000, True),
                                                             ("left", 250_000_000, True),
                                                             ("left", 500_000_000, False)]
    assert events[0].parameters == (("law", "cubic_velocity"), ("cubic_velocity.gain_s_per_ue2", 2.0e-4))
    assert events[2].parameters == ()
    assert all(decode(encode(s)) == s for s in p.segments())
    write_program(tmp_path / "p.yaml", p)
    assert load_program(tmp_path / "p.yaml") == p
    assert "parameters" not in yaml.safe_load((tmp_path / "p.yaml").read_text())["excitation_program"]["events"][1]


@pytest.mark.parametrize("event, message", [
    ({"at_s": 0.5, "tail": "right", "enabled": True, "gain": 1.0}, "unknown field excitation_program.events[0].gain"),
    ({"at_s": 0.5, "tail": "middle", "enabled": True}, "tail = 'middle' is not accepted"),
    ({"at_s": 0.5, "tail": "right", "enabled": "yes"}, "enabled = 'yes' must be true or false"),
    ({"at_s": 0.5, "tail": "right"}, "give enabled and/or parameters"),
    ({"at_s": 0.5, "tail": "right", "parameters": {"law": [1, 2]}}, "must be a number, true/false or a string"),
    ({"at_s": 2.0, "tail": "right", "enabled": True}, "after the program's end"),
    ({"tail": "right", "enabled": True}, "missing field excitation_program.events[0].at_s"),
])
def test_program_parser_refuses_bad_controller_events_in_one_line(event, message):
    with pytest.raises(ConfigError) as err:
        _program([{"kind": "controller", **event}])
    assert message in str(err.value) and "\n" not in str(err.value)


def _run(core, strain, start_k=0):
    return np.array([core.step((start_k + k) * PERIOD_NS, x) for k, x in enumerate(strain)])


def test_controller_event_acts_at_the_first_sample_at_or_after_its_time_before_that_command():
    core = _core(law="linear_velocity", enabled=False, transfer_time_s=0.0)
    # 0.0101 s lies between samples 20 and 21: the event belongs to sample 21.
    p = program_from_mapping({"output": "shaker", "steps": [{"kind": "quiet", "duration_s": 1.0}], "events": [
        {"kind": "controller", "at_s": 0.0101, "tail": "right", "enabled": True,
         "parameters": {"linear_velocity.gain_per_s": 10.0}},
        {"kind": "controller", "at_s": 0.015, "tail": "right", "parameters": {"linear_velocity.gain_per_s": 4.0}},
        {"kind": "controller", "at_s": 0.02, "tail": "left", "enabled": False}]})
    for segment in p.segments():
        core.push_segment(segment)
    strain = 10.0 * np.sin(2 * np.pi * 9.0 * np.arange(40) * H)
    volts, velocity = [], []
    for k, x in enumerate(strain):
        volts.append(core.step(k * PERIOD_NS, x))
        velocity.append(core.velocity_ue_per_s)
    assert all(v == 0.0 for v in volts[:21]) and volts[21] != 0.0
    # Sample 21's command is already -G u' / K with the new gain (no ramp: transfer_time_s = 0); an event
    # exactly at a sample time (0.015 s = sample 30) acts on that sample.
    k_v = PLANT.right.actuator_gain_ue_per_s2_v
    assert volts[21] == pytest.approx(-10.0 * velocity[21] / k_v, rel=1e-12)
    assert volts[29] == pytest.approx(-10.0 * velocity[29] / k_v, rel=1e-12)
    assert volts[30] == pytest.approx(-4.0 * velocity[30] / k_v, rel=1e-12)
    assert core.settings.linear_velocity.gain_per_s == 4.0 and core.applied_events == 2  # the left one is not ours


def test_controller_refuses_unknown_read_only_and_out_of_range_parameters():
    core = _core()
    with pytest.raises(ConfigError, match="unknown controller parameter 'gain'"):
        core.set_parameters({"gain": 2.0e-7})
    with pytest.raises(ConfigError, match="safety.voltage_limit_v is fixed at start"):
        core.set_parameters({"safety.voltage_limit_v": 1000.0})
    with pytest.raises(ConfigError, match=r"ppf.damping_ratio = 1.5 is out of range; accepted: >= 0 and < 1"):
        core.set_parameters({"ppf.damping_ratio": 1.5})
    with pytest.raises(ConfigError, match="law = 'pid' is not accepted"):
        core.set_parameters({"law": "pid"})
    with pytest.raises(ConfigError, match="tracker.band_low_hz = 40 must be below band_high_hz"):
        core.set_parameters({"tracker.band_low_hz": 40.0})
    assert core.settings == default_settings("right", PLANT)  # nothing changed
    # A program event with a bad name is refused when the segment arrives; the segment itself is kept.
    p = _program([{"kind": "controller", "at_s": 0.1, "tail": "right", "parameters": {"gain": 1.0}},
                  {"kind": "controller", "at_s": 0.2, "tail": "right", "enabled": False}])
    first = next(p.segments())
    with pytest.raises(ConfigError, match="right controller refused the controller event at 0.1 s"):
        core.push_segment(first)
    assert core.rejected_events == 1 and core.covers(0)
    _run(core, np.zeros(500))
    assert core.applied_events == 1 and not core.settings.enabled


def test_setup_is_validated_and_separate_from_the_run_time_settings():
    setup = default_setup("left", PLANT)
    assert setup.actuator_gain_ue_per_s2_v == PLANT.left.actuator_gain_ue_per_s2_v
    with pytest.raises(ConfigError, match="unknown controller setup parameter 'law'"):
        setup_with_parameters(setup, {"law": "zero"})
    # The sample rate is the rig's fact (its description), not a setting of the controller.
    with pytest.raises(ConfigError, match="unknown controller setup parameter 'sample_rate_hz'"):
        setup_with_parameters(setup, {"sample_rate_hz": 2000.0})
    with pytest.raises(ConfigError, match="sample_rate_hz = 3000 gives a sample period that is not a whole number"):
        TailControllerCore("left", setup, default_settings("left", PLANT),
                           types.SimpleNamespace(sample_rate_hz=3000.0, acquisition_filter=RIG.acquisition_filter))
    assert not set(dataclasses.asdict(setup)) & set(dataclasses.asdict(default_settings("left", PLANT)))
    with pytest.raises(ConfigError, match="velocity.observer_bandwidth_hz = 900 is too high"):
        TailControllerCore("left", setup, with_parameters(default_settings("left", PLANT),
                                                          {"velocity.observer_bandwidth_hz": 900.0}), RIG)


def _sine(n, amplitude=50.0, hz=9.0, start_k=0):
    return amplitude * np.sin(2 * np.pi * hz * (start_k + np.arange(n)) * H)


def _bumpless_scenario(transfer, switch):
    """Linear law on, off, on again, then (``switch``) a change to cubic, 0.5 s each: commands, law outputs.

    The low-pass velocity estimate does not depend on the commands (the observer's does), so the
    scenarios' laws see the same velocity whatever was commanded.
    """
    core = _core(law="linear_velocity", transfer_time_s=transfer, **{"velocity.method": "lowpass"})
    n = int(0.5 / H)
    volts, law = [], []
    for phase in range(4):
        if phase == 1:
            core.set_enabled(False)
        elif phase == 2:
            core.set_enabled(True)
        elif phase == 3 and switch:  # ~70 V here, like the linear law's 140 V
            core.set_parameters({"law": "cubic_velocity", "cubic_velocity.gain_s_per_ue2": 3.0e-7,
                                 "transfer_time_s": transfer if switch == "ramp" else 0.0})
        for k, x in enumerate(_sine(n, 25.0, start_k=phase * n)):
            volts.append(core.step((phase * n + k) * PERIOD_NS, x))
            law.append(core.law_voltage_v)
    assert not core.transferring
    return np.array(volts), np.array(law), n


def test_disable_enable_and_law_change_are_bumpless():
    transfer = 0.1
    v, law, n = _bumpless_scenario(transfer, "ramp")
    assert np.abs(law[n - 400:n]).max() > 40.0  # a real command: 5 x (> 800 ue/s) / 100 V
    ramp = int(round(transfer / H))
    j = np.arange(1, ramp + 1)
    # The law keeps running while off; its output is ramped down, held at 0 V, ramped up over transfer_time_s.
    assert np.array_equal(v[:n], law[:n])
    assert np.allclose(v[n: n + ramp], law[n: n + ramp] * (1 - j / ramp), rtol=0, atol=1e-9)
    assert np.all(v[n + ramp: 2 * n] == 0.0)
    assert np.allclose(v[2 * n: 2 * n + ramp], law[2 * n: 2 * n + ramp] * j / ramp, rtol=0, atol=1e-9)
    assert np.array_equal(v[2 * n + ramp: 3 * n], law[2 * n + ramp: 3 * n])
    # The law change is a linear crossfade from the old law's command to the new law's output.
    old, _, _ = _bumpless_scenario(transfer, None)
    _, new, _ = _bumpless_scenario(transfer, "jump")
    k = 3 * n + np.arange(ramp + 50)
    weight = np.minimum(1.0, (np.arange(ramp + 50) + 1) / ramp)
    assert np.allclose(v[k], old[k] + weight * (new[k] - old[k]), rtol=0, atol=1e-9)
    assert np.abs(new[k] - old[k]).max() > 20.0  # without the ramp this would be the jump
    # Nowhere a jump: a sample-to-sample change stays within the laws' own rate plus the ramp's share.
    own = max(np.abs(np.diff(old[:n])).max(), np.abs(np.diff(new[3 * n:])).max())
    assert np.abs(np.diff(v)).max() < own + 2.0 * np.abs(law).max() * H / transfer


def test_hostile_strain_stream_never_leaves_the_limits_and_invalid_samples_command_zero():
    limit, slew = 100.0, 2.0e4
    core = _core(setup={"safety.voltage_limit_v": limit, "safety.slew_limit_v_per_s": slew},
                 law="linear_velocity", **{"linear_velocity.gain_per_s": 1.0e3, "transfer_time_s": 0.0})
    rng = np.random.default_rng(7)
    pieces = [_sine(400, 300.0),                      # wants +/- 17000 V
              np.full(40, np.nan), _sine(200, 300.0, start_k=440),
              np.full(40, np.inf), np.full(40, -np.inf), np.full(40, 1e9), np.full(40, -1e9),
              np.where(np.arange(400) % 50 < 25, 1500.0, -1500.0),   # steps
              rng.choice([np.nan, 0.0, 1e300, -5.0, np.inf], 400), _sine(400, 300.0)]
    strain = np.concatenate(pieces)
    volts = _run(core, strain)
    assert np.all(np.isfinite(volts))
    assert np.abs(volts).max() <= limit
    assert np.abs(np.diff(np.concatenate([[0.0], volts]))).max() <= slew * H * (1 + 1e-12)
    assert np.abs(volts).max() == limit  # the limits really were reached
    invalid = ~(np.abs(strain) <= 2000.0)
    assert core.safety.invalid_samples == invalid.sum()
    # Every invalid sample's command moves toward 0 V (by the slew step) and a run of them reaches 0 V.
    for k in np.flatnonzero(invalid[1:]) + 1:
        assert abs(volts[k]) <= max(abs(volts[k - 1]) - slew * H, 0.0) + 1e-9
    start = sum(len(p) for p in pieces[:3])
    assert np.all(volts[start + int(limit / (slew * H)): start + 160] == 0.0)
    s = core.status()
    assert s["amplitude_limit_hits"] > 0 and s["slew_limit_hits"] > 0 and s["saturation_time_s"] > 0.0
    assert s["invalid_commands"] == 0  # the law never saw a non-finite strain
    assert np.isfinite(core.velocity_ue_per_s) and np.isfinite(core.law_voltage_v)


def test_controller_cores_are_independent_and_repeatable():
    a = make_controllers(PLANT, RIG, {"law": "ppf"})
    b = make_controllers(PLANT, RIG, {"law": "ppf"})
    strain = _sine(2000, 30.0)
    assert np.array_equal(_run(a["right"], strain), _run(b["right"], strain))
    assert not np.array_equal(_run(a["left"], strain), _run(b["right"], strain, start_k=2000))
    assert isinstance(a["left"].settings, ControllerSettings) and a["left"].tail == "left"
    assert math.isclose(a["left"].model.natural_frequency_rad_s, 2 * math.pi * PLANT.left.natural_frequency_hz)
