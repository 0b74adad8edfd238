"""Excitation programs: parsing, expansion into segments, continuity, random input, events, the wire codec."""

import math

import numpy as np
import pytest
import yaml

from tail_common.errors import ConfigError
from tail_common.segments import OPEN_END, decode, encode, segment_forcing
from tail_excitation.programs import load_program, program_from_mapping, write_program


def prog(**fields):
    return program_from_mapping({"output": "shaker", **fields})


SWEEP = {"kind": "frequency_sweep", "amplitude_g": 3.2, "start_hz": 15.5, "stop_hz": 18.5, "step_hz": 0.1,
         "settle_s": 20.0, "measure_s": 5.0, "direction": "up_down"}


def test_frequency_sweep_visits_the_grid_up_then_down_with_a_dwell_per_step():
    p = prog(steps=[SWEEP])
    segs = list(p.segments())
    assert p.step_count() == 31 + 30
    assert p.duration_s == pytest.approx(61 * 25.0)
    measure = [s for s in segs if s.step and s.step.stage == "measure"]
    freqs = [s.frequency_hz for s in measure]
    assert freqs[:31] == pytest.approx([15.5 + 0.1 * i for i in range(31)])
    assert freqs[31:] == pytest.approx([18.4 - 0.1 * i for i in range(30)])
    assert [s.step.direction for s in measure] == ["up"] * 31 + ["down"] * 30
    settle = [s for s in segs if s.step and s.step.stage == "settle"]
    assert all((s.end_ns - s.start_ns) == 20_000_000_000 for s in settle)
    assert all((s.end_ns - s.start_ns) == 5_000_000_000 for s in measure)
    assert segs[-1].end_ns == OPEN_END and segs[-1].waveform == "zero"


def test_segments_are_contiguous_and_phase_continuous():
    segs = list(prog(steps=[SWEEP]).segments())
    for a, b in zip(segs[:-2], segs[1:-1]):
        assert a.end_ns == b.start_ns
        fa = segment_forcing(a, 9000.0, a.start_ns)
        fb = segment_forcing(b, 9000.0, b.start_ns)
        t = b.start_ns * 1e-9
        # The shaker signal has no jump where the generator retunes.
        assert fa(t)[0] == pytest.approx(fb(t)[0], abs=1e-9)


def test_amplitude_sweep_and_down_direction():
    p = prog(steps=[{"kind": "amplitude_sweep", "frequency_hz": 18.0, "start_g": 2.4, "stop_g": 3.4,
                     "step_g": 0.1, "settle_s": 10.0, "measure_s": 2.0, "direction": "down"}])
    measure = [s for s in p.segments() if s.step and s.step.stage == "measure"]
    assert [s.amplitude_g for s in measure] == pytest.approx([3.4 - 0.1 * i for i in range(11)])
    assert {s.frequency_hz for s in measure} == {18.0}


def test_random_step_is_seeded_band_limited_and_has_its_rms():
    fields = dict(steps=[{"kind": "random", "rms_g": 0.5, "duration_s": 20.0, "bandwidth_hz": 50.0}], seed=3)
    a = [s for s in prog(**fields).segments() if s.waveform == "samples"]
    b = [s for s in prog(**fields).segments() if s.waveform == "samples"]
    assert a == b
    x = np.concatenate([s.samples_g[0] for s in a])
    assert len(x) == 40000
    assert np.std(x) == pytest.approx(0.5, rel=0.05)
    spectrum = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(len(x), 1 / 2000.0)
    assert spectrum[f > 150].mean() < 1e-3 * spectrum[f < 40].mean()
    other = [s for s in prog(**{**fields, "seed": 4}).segments() if s.waveform == "samples"]
    assert other != a


def test_exciter_random_drives_each_tail_independently():
    p = program_from_mapping({"output": "exciter",
                              "steps": [{"kind": "random", "rms_g": 0.1, "duration_s": 2.0}]})
    seg = next(s for s in p.segments() if s.waveform == "samples")
    right, left = (np.array(ch) for ch in seg.samples_g)
    assert abs(np.corrcoef(right, left)[0, 1]) < 0.1


def test_hammer_series_with_double_hits_expand_into_events():
    p = prog(steps=[{"kind": "quiet", "duration_s": 60.0}],
             events=[{"kind": "hammer", "at_s": 1.0, "tail": "left", "peak_force_ue_per_s2": 2e4, "count": 5,
                      "interval_s": 10.0, "double_hit_delay_s": 0.004}])
    events = [e for s in p.segments() for e in s.events]
    assert [e.t_ns for e in events if not e.rebound] == [int(1e9 + 1e10 * i) for i in range(5)]
    assert [e.t_ns for e in events if e.rebound] == [int(1.004e9 + 1e10 * i) for i in range(5)]
    assert all(e.peak_force_ue_per_s2 == 1e4 for e in events if e.rebound)


def test_unknown_field_is_named():
    with pytest.raises(ConfigError) as err:
        prog(steps=[{"kind": "sine", "amplitude_g": 3.0, "frequncy_hz": 18.0}])
    message = str(err.value)
    assert "unknown field excitation_program.steps[0].frequncy_hz" in message
    assert "frequency_hz" in message and "\n" not in message


@pytest.mark.parametrize("fields,expected", [
    ({"steps": [{"kind": "sine", "amplitude_g": -1.0, "frequency_hz": 18.0}]}, "amplitude_g = -1.0 is out of range"),
    ({"steps": [{"kind": "wobble"}]}, "kind = 'wobble' is unknown"),
    ({"steps": [{"kind": "quiet", "duration_s": 0.0}, {"kind": "quiet", "duration_s": 1.0}]},
     "only allowed for the last step"),
    ({"steps": [{"kind": "quiet", "duration_s": 10.0}],
      "events": [{"kind": "pluck", "at_s": 12.0, "tail": "right", "strain_ue": 5.0}]}, "after the program's end"),
    ({"steps": [{"kind": "quiet", "duration_s": 10.0}],
      "events": [{"kind": "pluck", "at_s": 1.0, "tail": "middle", "strain_ue": 5.0}]}, "tail = 'middle'"),
    ({"steps": []}, "steps is empty"),
    ({"steps": [{"kind": "quiet", "duration_s": 1.0}], "colour": "red"}, "unknown field excitation_program.colour"),
])
def test_bad_programs_are_refused_with_one_line(fields, expected):
    with pytest.raises(ConfigError) as err:
        prog(**fields)
    assert expected in str(err.value) and "\n" not in str(err.value)


def test_program_file_round_trip(tmp_path):
    p = prog(steps=[SWEEP, {"kind": "sine", "amplitude_g": 1.0, "frequency_hz": 9.0, "duration_s": 3.0,
                            "phase_rad": 0.5}],
             events=[{"kind": "pluck", "at_s": 2.0, "tail": "left", "strain_ue": -7.0}])
    path = tmp_path / "program.yaml"
    write_program(path, p)
    assert load_program(path) == p
    assert "excitation_program" in yaml.safe_load(path.read_text())


def test_segment_codec_round_trips_and_rejects_unknown_fields():
    segs = list(prog(steps=[SWEEP], events=[{"kind": "pluck", "at_s": 3.0, "tail": "right", "strain_ue": 5.0}])
                .segments())
    assert all(decode(encode(s)) == s for s in segs)
    text = encode(segs[0]).replace('"waveform"', '"wave_form"')
    with pytest.raises(ConfigError, match="unknown field 'wave_form'"):
        decode(text)
    with pytest.raises(ConfigError, match="schema"):
        decode('{"schema": "something/9"}')
    with pytest.raises(ConfigError, match="not JSON"):
        decode("{")


def test_exciter_sine_converts_g_and_applies_tail_gain_and_phase():
    p = program_from_mapping({"output": "exciter", "tail_gain": {"right": 1.0, "left": 0.5},
                              "tail_phase_rad": {"right": 0.0, "left": math.pi},
                              "steps": [{"kind": "sine", "amplitude_g": 2.0, "frequency_hz": 9.0,
                                         "duration_s": 1.0, "phase_rad": 0.0}]})
    seg = next(p.segments())
    f = segment_forcing(seg, 9000.0, 0)
    ab, d1, d2 = f(0.0)
    assert ab == 0.0 and d1 == pytest.approx(18000.0) and d2 == pytest.approx(-9000.0)
