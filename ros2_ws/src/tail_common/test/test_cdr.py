"""The per-sample messages as bytes: tail_common.cdr against rclpy's own serializer (an independent method)."""

import math
import struct

import pytest
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from tail_common import cdr
from tail_common.ros.stamps import ns_from_stamp, stamp_from_ns

STAMPS_NS = (0, 1, 499_999_999, 1_000_000_000, 1_234_500_000, 86_400 * 1_000_000_000 + 7)


@pytest.mark.parametrize("t_ns", STAMPS_NS)
def test_joint_state_bytes_are_what_rclpy_reads_as_the_message(t_ns):
    sample = cdr.JointStateEncoder("right_tail_gage", "right_tail").encode(t_ns, -12.375, 4.5e3)
    m = deserialize_message(sample, JointState)
    assert ns_from_stamp(m.header.stamp) == t_ns and m.header.frame_id == "right_tail_gage"
    assert list(m.name) == ["right_tail"] and list(m.position) == [-12.375] and list(m.effort) == [4.5e3]
    assert list(m.velocity) == []
    command = cdr.JointStateEncoder("left_tail_pzt", "left_tail", position=False).encode(t_ns, effort=-199.5)
    m = deserialize_message(command, JointState)
    assert list(m.position) == [] and list(m.effort) == [-199.5] and m.header.frame_id == "left_tail_pzt"


def _joint_state(t_ns, names, position, velocity, effort, frame="f"):
    m = JointState(name=names, position=position, velocity=velocity, effort=effort)
    m.header.stamp = stamp_from_ns(t_ns)
    m.header.frame_id = frame
    return m


@pytest.mark.parametrize("names, position, velocity, effort", [
    (["right_tail"], [1.5], [], [-2.25]),
    (["right_tail"], [], [], [3.0]),          # a command: no position
    (["right_tail"], [7.0], [], []),          # no effort
    (["a", "bb", "ccc"], [0.1, 0.2, 0.3], [9.0, 9.0, 9.0], [5.0, 6.0, 7.0]),  # any publisher's layout
    ([], [], [], []),
])
def test_joint_states_rclpy_serialized_decode_to_their_first_elements(names, position, velocity, effort):
    for frame in ("", "x", "right_tail_gage_with_a_longer_frame"):
        data = serialize_message(_joint_state(987_654_321_000, names, position, velocity, effort, frame))
        t_ns, p, e = cdr.decode_joint_state(data)
        assert t_ns == 987_654_321_000
        assert p == (position[0] if position else None) and e == (effort[0] if effort else None)
        assert cdr.decode_stamped_joint_state(data) == (t_ns, frame, p, e)


def test_nan_and_infinities_pass_through_unchanged():
    data = cdr.JointStateEncoder("f", "n").encode(5, math.nan, math.inf)
    _, p, e = cdr.decode_joint_state(data)
    assert math.isnan(p) and e == math.inf
    assert list(deserialize_message(data, JointState).effort) == [math.inf]


def test_bytes_that_are_not_a_joint_state_raise_one_line_errors():
    good = serialize_message(_joint_state(1, ["right_tail"], [1.0], [], [2.0]))
    for bad in (b"", b"\x00\x01\x00\x00", good[:40], good[:-12], b"\x07" + good[1:]):
        for decode in (cdr.decode_joint_state, cdr.decode_stamped_joint_state):
            with pytest.raises(cdr.CdrError) as err:
                decode(bad)
            assert "\n" not in str(err.value)
    # A string length pointing past the end of the message.
    for decode in (cdr.decode_joint_state, cdr.decode_stamped_joint_state):
        with pytest.raises(cdr.CdrError):
            decode(good[:12] + struct.pack("<I", 10_000) + good[16:])
    # A frame id without its NUL (or of length 0) is not a rig sample's header.
    unterminated = bytearray(good)
    unterminated[15 + struct.unpack_from("<I", good, 12)[0]] = ord("x")
    with pytest.raises(cdr.CdrError, match="NUL-terminated"):
        cdr.decode_stamped_joint_state(bytes(unterminated))
    with pytest.raises(cdr.CdrError):
        cdr.decode_stamped_joint_state(good[:12] + struct.pack("<I", 0) + good[16:])


def test_accel_vector_clock_and_header_bytes_are_what_rclpy_reads():
    for t_ns in STAMPS_NS:
        a = deserialize_message(cdr.AccelStampedEncoder("shaker_head").encode(t_ns, -29.43), AccelStamped)
        assert ns_from_stamp(a.header.stamp) == t_ns and a.header.frame_id == "shaker_head"
        assert (a.accel.linear.x, a.accel.linear.y, a.accel.linear.z) == (0.0, 0.0, -29.43)
        assert (a.accel.angular.x, a.accel.angular.y, a.accel.angular.z) == (0.0, 0.0, 0.0)
        v = deserialize_message(cdr.Vector3StampedEncoder("right_tail_pzt").encode(t_ns, 1e-3, 2e-3, -3e-3),
                                Vector3Stamped)
        assert ns_from_stamp(v.header.stamp) == t_ns and (v.vector.x, v.vector.y, v.vector.z) == (1e-3, 2e-3, -3e-3)
        assert ns_from_stamp(deserialize_message(cdr.encode_clock(t_ns), Clock).clock) == t_ns
        h = deserialize_message(cdr.HeaderEncoder("/bag_recorder").encode(t_ns), Header)
        assert ns_from_stamp(h.stamp) == t_ns and h.frame_id == "/bag_recorder"


def test_decoders_read_rclpy_serialized_accel_clock_and_header():
    a = AccelStamped()
    a.header.stamp = stamp_from_ns(3_000_000_007)
    a.header.frame_id = "shaker_head"
    a.accel.linear.z = 12.5
    assert cdr.decode_accel_z(serialize_message(a)) == (3_000_000_007, 12.5)
    assert cdr.decode_clock(serialize_message(Clock(clock=stamp_from_ns(42)))) == 42
    h = Header(frame_id="/a_node", stamp=stamp_from_ns(1_500_000_000))
    assert cdr.decode_header(serialize_message(h)) == (1_500_000_000, "/a_node")
    with pytest.raises(cdr.CdrError):
        cdr.decode_header(serialize_message(h)[:14])
