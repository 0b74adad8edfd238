"""The wire protocol: round trips, and every refusal one ProtocolError line -- whatever the bytes."""

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tail_rig_bridge import protocol

SESSION = protocol.session_hash("s0123456789abcdef")
finite32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


def test_the_header_is_the_documented_32_bytes_little_endian():
    data = protocol.encode_sample(SESSION, 7, protocol.LATE_COMMAND, (1.0, -2.0, 0.5, 0.0, 3.0))
    assert protocol.HEADER.size == 32 and len(data) == 32 + 5 * 4
    assert data[:4] == b"TTRB"
    assert struct.unpack_from("<H", data, 4)[0] == protocol.PROTOCOL_VERSION
    assert data[6] == protocol.SAMPLE
    assert struct.unpack_from("<Q", data, 8)[0] == SESSION
    assert struct.unpack_from("<Q", data, 16)[0] == 7
    assert struct.unpack_from("<I", data, 24)[0] == protocol.LATE_COMMAND
    assert struct.unpack_from("<H", data, 28)[0] == 5
    assert struct.unpack_from("<5f", data, 32) == (1.0, -2.0, 0.5, 0.0, 3.0)


def test_the_session_hash_is_sha256s_first_eight_bytes():
    import hashlib

    expected = int.from_bytes(hashlib.sha256(b"s0123456789abcdef").digest()[:8], "little")
    assert SESSION == expected and protocol.session_hash("another") != SESSION


@given(counter=st.integers(0, 2**64 - 1), status=st.integers(0, 2**32 - 1),
       values=st.tuples(finite32, finite32, finite32, finite32, finite32))
def test_a_sample_round_trips(counter, status, values):
    d = protocol.decode(protocol.encode_sample(SESSION, counter, status, values), SESSION)
    assert (d.kind, d.session, d.counter, d.status, d.values) == (protocol.SAMPLE, SESSION, counter, status, values)


@given(counter=st.integers(0, 2**64 - 1), values=st.tuples(finite32, finite32))
def test_a_command_round_trips(counter, values):
    d = protocol.decode(protocol.encode_command(SESSION, counter, protocol.ARMED | protocol.LEFT_VALID, values))
    assert (d.kind, d.counter, d.status, d.values) == (protocol.COMMAND, counter,
                                                       protocol.ARMED | protocol.LEFT_VALID, values)


def test_a_segment_carries_its_json_and_an_oversize_one_is_refused_at_encoding():
    d = protocol.decode(protocol.encode_segment(SESSION, 3, '{"a": "\u00e9"}'))
    assert (d.kind, d.counter, d.text) == (protocol.SEGMENT, 3, '{"a": "\u00e9"}')
    with pytest.raises(ValueError, match="more than a datagram holds"):
        protocol.encode_segment(SESSION, 4, "x" * protocol.MAX_DATAGRAM_BYTES)


def _refused(data, session=None) -> protocol.ProtocolError:
    with pytest.raises(protocol.ProtocolError) as info:
        protocol.decode(data, session)
    assert "\n" not in str(info.value) and info.value.reason in protocol.REASONS
    return info.value


def test_unknown_version_foreign_session_and_garbled_datagrams_are_one_line_each():
    good = protocol.encode_sample(SESSION, 1, 0, (0.0,) * 5)
    assert _refused(good[:31]).reason == "short"
    assert _refused(b"XXXX" + good[4:]).reason == "magic"
    err = _refused(good[:4] + struct.pack("<H", 2) + good[6:])
    assert err.reason == "version" and "version 2" in str(err) and "speaks version 1" in str(err)
    assert _refused(good[:6] + b"\x09" + good[7:]).reason == "kind"
    assert _refused(good + b"\x00").reason == "length"
    assert _refused(good[:-4]).reason == "length"
    assert _refused(good[:32] + struct.pack("<5f", 0, 0, math.nan, 0, 0)).reason == "value"
    assert _refused(protocol.encode_command(SESSION, 1, 0, (math.inf, 0.0))).reason == "value"
    err = _refused(good, protocol.session_hash("another"))
    assert err.reason == "session" and "another graph" in str(err)
    assert _refused(protocol.encode_sample(0, 1, 0, (0.0,) * 5), SESSION).reason == "session"  # unbound target
    assert _refused("text").reason == "short"


@settings(max_examples=300)
@given(st.binary(max_size=200))
def test_arbitrary_bytes_decode_or_raise_only_our_error(data):
    try:
        protocol.decode(data, SESSION)
    except protocol.ProtocolError as err:
        assert "\n" not in str(err)


@settings(max_examples=300)
@given(st.integers(0, 51), st.integers(0, 255))
def test_one_corrupted_byte_of_a_valid_datagram_is_refused_or_decodes_to_a_datagram(at, byte):
    data = bytearray(protocol.encode_sample(SESSION, 9, 0, (1.0, 2.0, 3.0, 4.0, 5.0)))
    data[at] = byte
    try:
        d = protocol.decode(bytes(data), SESSION)
    except protocol.ProtocolError:
        return
    assert d.kind == protocol.SAMPLE and len(d.values) == 5 and all(math.isfinite(v) for v in d.values)
