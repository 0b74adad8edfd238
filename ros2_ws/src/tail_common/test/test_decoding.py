"""Property-based tests (hypothesis) of the topic boundary's codecs: any input is a value or one ConfigError."""

import dataclasses
import json
import math

from hypothesis import HealthCheck, given, settings, strategies as st

from tail_common.errors import ConfigError
from tail_common.json_documents import decode_document
from tail_common.rig_description import decode as decode_description
from tail_common.segments import OPEN_END, SCHEMA, Event, Segment, StepInfo, decode, encode

SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-2**80, max_value=2**80)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=20),
    lambda children: st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=12), children, max_size=5),
    max_leaves=30)

small_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                          lambda children: st.lists(children, max_size=3), max_leaves=5)

_SEGMENT_FIELDS = [f.name for f in dataclasses.fields(Segment)]
_EVENT_FIELDS = [f.name for f in dataclasses.fields(Event)]


def _is_value_or_config_error(decoder, text) -> None:
    try:
        decoder(text)
    except ConfigError as err:
        assert "\n" not in str(err) and str(err)  # one line, naming the problem
    # any other exception propagates and fails the test


@SETTINGS
@given(st.text(max_size=300) | st.binary(max_size=100) | json_values | st.integers())
def test_anything_on_the_segments_topic_decodes_to_a_segment_or_one_config_error(value):
    _is_value_or_config_error(decode, value)
    _is_value_or_config_error(decode, json.dumps(value) if not isinstance(value, bytes) else value)


# Segment-shaped documents with every field present and each value drawn from anything JSON can hold:
# wrong types, huge integers, nesting where a number belongs.
segment_like = st.fixed_dictionaries(
    {"schema": st.just(SCHEMA)},
    optional={name: small_json | st.integers()
              | st.lists(st.dictionaries(st.sampled_from(_EVENT_FIELDS), small_json, max_size=8), max_size=2)
              for name in _SEGMENT_FIELDS})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(segment_like)
def test_segment_shaped_documents_with_hostile_values_are_a_segment_or_one_config_error(doc):
    _is_value_or_config_error(decode, json.dumps(doc))


def test_deep_nesting_and_huge_documents_are_one_config_error():
    for text in ("[" * 200_000 + "]" * 200_000, '{"schema": "' + "x" * (5 << 20) + '"}',
                 json.dumps({"schema": SCHEMA, "index": 0, "start_ns": 0, "end_ns": -1, "output": "shaker",
                             "waveform": "zero", "events": [{"kind": "controller", "t_ns": 0, "tail": "right",
                                                             "parameters": [["law", {"a": [[[[1]]]]}]]}]}),
                 '{"schema": "tail_excitation_segment/1", "index": NaN}'):
        _is_value_or_config_error(decode, text)
        try:
            decode(text)
            raise AssertionError("decoded")
        except ConfigError:
            pass


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@st.composite
def segments(draw):
    """Valid segments of every waveform and output, with events inside them."""
    start = draw(st.integers(min_value=0, max_value=10**12))
    length = draw(st.integers(min_value=1, max_value=10**10))
    waveform = draw(st.sampled_from(("zero", "sine", "samples")))
    output = draw(st.sampled_from(("shaker", "exciter")))
    end = OPEN_END if waveform != "samples" and draw(st.booleans()) else start + length
    samples, period = (), 0
    if waveform == "samples":
        period = draw(st.integers(min_value=1, max_value=length))
        n = -(-length // period)
        if n > 200:
            period, n = -(-length // 200), 200
            n = -(-length // period)
        channels = 1 if output == "shaker" else 2
        samples = tuple(tuple(draw(st.lists(finite, min_size=n, max_size=n))) for _ in range(channels))
    t_events = draw(st.lists(st.integers(min_value=start, max_value=start + length - 1), max_size=3))
    events = tuple(Event(kind="pluck", t_ns=t, tail=draw(st.sampled_from(("right", "left"))),
                         strain_ue=draw(finite)) for t in t_events)
    step = draw(st.none() | st.builds(StepInfo, index=st.integers(0, 100), count=st.integers(1, 100),
                                      kind=st.sampled_from(("sine", "random")), stage=st.sampled_from(("run",)),
                                      label=st.text(max_size=10), frequency_hz=finite, amplitude_g=finite,
                                      direction=st.sampled_from(("", "up"))))
    return Segment(index=draw(st.integers(0, 10**6)), start_ns=start, end_ns=end, output=output, waveform=waveform,
                   amplitude_g=draw(finite), frequency_hz=draw(finite), phase_rad=draw(finite),
                   tail_gain=(draw(finite), draw(finite)), tail_phase_rad=(draw(finite), draw(finite)),
                   sample_period_ns=period, samples_g=samples, events=events, step=step,
                   session_id=draw(st.sampled_from(("", "3f2a", "lab-rig.1"))))


@SETTINGS
@given(segments())
def test_every_valid_segment_round_trips_exactly(segment):
    assert decode(encode(segment)) == segment


@SETTINGS
@given(json_values | st.text(max_size=200), st.text(max_size=30))
def test_any_document_decodes_to_its_body_or_one_config_error(value, schema):
    text = json.dumps(value) if not isinstance(value, str) else value
    try:
        body = decode_document(text, schema, "document")
    except ConfigError as err:
        assert "\n" not in str(err)
    else:
        assert isinstance(body, dict) and json.loads(text)["schema"] == schema


@SETTINGS
@given(json_values | st.text(max_size=200))
def test_anything_on_the_description_topic_is_a_description_or_one_config_error(value):
    _is_value_or_config_error(decode_description, json.dumps(value) if not isinstance(value, str) else value)


def test_non_finite_numbers_are_refused_in_segments():
    base = {"schema": SCHEMA, "index": 0, "start_ns": 0, "end_ns": -1, "output": "shaker", "waveform": "sine",
            "amplitude_g": 1.0, "frequency_hz": 18.0}
    for name in ("amplitude_g", "frequency_hz", "phase_rad"):
        for bad in (math.inf, -math.inf, math.nan):
            try:
                decode(json.dumps({**base, name: bad}))
                raise AssertionError(f"{name} = {bad} decoded")
            except ConfigError:
                pass
