"""The rig's per-sample messages as CDR bytes: encode and decode without rclpy's message objects (ROS-free).

The sample and command topics carry common_interfaces types (``sensor_msgs/JointState``,
``geometry_msgs/AccelStamped``, ``geometry_msgs/Vector3Stamped``, ``rosgraph_msgs/Clock``;
:mod:`tail_common.topics`). rclpy turns every message it publishes or takes into a Python object
and back, field by field; measured on this rig (``benchmarks/step_breakdown.py``) that conversion
is most of what a node spends per sample -- building a JointState, setting its stamp and publishing
it costs several times publishing the same bytes, and taking one costs more still. The nodes
therefore publish the serialized bytes (``Publisher.publish(bytes)``) and subscribe with
``raw=True``, and this module writes and reads those bytes: the same messages on the wire, bit for
bit what rclpy's serializer writes up to padding (tested against ``rclpy.serialization``).

Encoding is XCDR1 as ROS 2 uses it: a 4-byte encapsulation header (``00 01 00 00``, little endian;
``00 00``: big endian), then the fields, each aligned to its size counted from the end of that
header; a string is its byte length including the NUL, then the bytes and the NUL; a sequence its
element count, then the elements. Encoders write zero padding and nothing after the payload
(some middlewares leave bytes there; decoders ignore them).

Decoders read what any publisher of the type may send (any frame id, names, array lengths) and
raise :class:`CdrError` -- one line -- for bytes that are not such a message, never return a
wrong value: an empty array's element is None (rclpy's object would have an empty array).
The layout functions are also what the bag reader decodes whole topics with
(:mod:`tail_bags.reader`).
"""

from __future__ import annotations

import struct

from .errors import TestbedError

__all__ = ["CdrError", "joint_state_layout", "accel_stamped_layout", "JointStateEncoder", "AccelStampedEncoder",
           "Vector3StampedEncoder", "HeaderEncoder", "encode_clock", "decode_joint_state", "decode_stamped_joint_state",
           "decode_stamp", "decode_header", "decode_clock", "decode_accel_z"]

_LE = b"\x00\x01\x00\x00"


class CdrError(TestbedError, ValueError):
    """Bytes that are not a serialized message of the expected type (one line: what and where)."""


def _align(offset: int, size: int) -> int:
    """CDR alignment, counted from the end of the 4-byte encapsulation header."""
    return 4 + (offset - 4 + size - 1) // size * size


def _endian(data: bytes) -> str:
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError(f"{len(data)} bytes do not start with a CDR encapsulation header and a stamp")
    return "<" if data[1] == 1 else ">"


def joint_state_layout(data: bytes) -> tuple[str, dict, list]:
    """Offsets of a JointState's stamp and first position/velocity/effort element, and its structure.

    Returns ``(endian, fields, structure)``: ``fields`` maps ``sec``, ``nanosec`` and each
    non-empty array's name to ``(offset, numpy dtype)``; the structure is the byte ranges that fix
    the layout (string lengths and contents, array lengths); padding and the bytes some middlewares
    leave after the payload are not part of it. Raises :class:`CdrError` for truncated bytes.
    """
    e = _endian(data)
    try:
        (n,) = struct.unpack_from(e + "I", data, 12)
        structure = [(12, 16 + n)]
        o = _align(16 + n, 4)
        (count,) = struct.unpack_from(e + "I", data, o)
        structure.append((o, o + 4))
        o += 4
        for _ in range(count):
            o = _align(o, 4)
            (n,) = struct.unpack_from(e + "I", data, o)
            structure.append((o, o + 4 + n))
            o += 4 + n
        fields = {"sec": (4, "i4"), "nanosec": (8, "u4")}
        for name in ("position", "velocity", "effort"):
            o = _align(o, 4)
            (count,) = struct.unpack_from(e + "I", data, o)
            structure.append((o, o + 4))
            o += 4
            if count:
                o = _align(o, 8)
                fields[name] = (o, "f8")
                o += 8 * count
    except struct.error:
        raise CdrError(f"JointState of {len(data)} bytes ends inside its fields") from None
    if o > len(data):
        raise CdrError(f"JointState of {len(data)} bytes is shorter than its fields ({o})")
    return e, fields, structure


def accel_stamped_layout(data: bytes) -> tuple[str, dict, list]:
    """Offsets of an AccelStamped's stamp and ``accel.linear.z``, and its structure (the frame id)."""
    e = _endian(data)
    (n,) = struct.unpack_from(e + "I", data, 12) if len(data) >= 16 else (len(data),)
    o = _align(16 + n, 8)
    if o + 48 > len(data):
        raise CdrError(f"AccelStamped of {len(data)} bytes is shorter than its fields ({o + 48})")
    return e, {"sec": (4, "i4"), "nanosec": (8, "u4"), "accel_z": (o + 16, "f8")}, [(12, 16 + n)]


def decode_stamp(data: bytes) -> int:
    """Header stamp (integer ns) of any Header-led message, or the time of a Clock (both lead with it)."""
    sec, nanosec = struct.unpack_from(_endian(data) + "iI", data, 4)
    return sec * 1_000_000_000 + nanosec


decode_clock = decode_stamp


def decode_joint_state(data: bytes) -> tuple[int, float | None, float | None]:
    """``(stamp_ns, position[0], effort[0])`` of a serialized JointState; None for an empty array."""
    e, fields, _ = joint_state_layout(data)
    sec, nanosec = struct.unpack_from(e + "iI", data, 4)
    position = struct.unpack_from(e + "d", data, fields["position"][0])[0] if "position" in fields else None
    effort = struct.unpack_from(e + "d", data, fields["effort"][0])[0] if "effort" in fields else None
    return sec * 1_000_000_000 + nanosec, position, effort


def decode_stamped_joint_state(data: bytes) -> tuple[int, str, float | None, float | None]:
    """``(stamp_ns, frame_id, position[0], effort[0])`` of a serialized JointState, in one pass.

    What a rig node needs of a sample or a command: the stamp, the frame (which carries the
    session, :mod:`tail_common.session`) and the value; the frame must be NUL-terminated
    (:func:`decode_header`'s rule). None for an empty array.
    """
    e, fields, structure = joint_state_layout(data)
    n = structure[0][1] - 16
    if n < 1 or data[15 + n] != 0:
        raise CdrError(f"JointState of {len(data)} bytes holds no NUL-terminated frame_id of {n} bytes")
    sec, nanosec = struct.unpack_from(e + "iI", data, 4)
    position = struct.unpack_from(e + "d", data, fields["position"][0])[0] if "position" in fields else None
    effort = struct.unpack_from(e + "d", data, fields["effort"][0])[0] if "effort" in fields else None
    return sec * 1_000_000_000 + nanosec, data[16:15 + n].decode("utf-8", errors="replace"), position, effort


def decode_accel_z(data: bytes) -> tuple[int, float]:
    """``(stamp_ns, accel.linear.z)`` of a serialized AccelStamped."""
    e, fields, _ = accel_stamped_layout(data)
    sec, nanosec = struct.unpack_from(e + "iI", data, 4)
    return sec * 1_000_000_000 + nanosec, struct.unpack_from(e + "d", data, fields["accel_z"][0])[0]


def decode_header(data: bytes) -> tuple[int, str]:
    """``(stamp_ns, frame_id)`` of a serialized std_msgs/Header."""
    e = _endian(data)
    try:
        sec, nanosec, n = struct.unpack_from(e + "iII", data, 4)
    except struct.error:
        raise CdrError(f"Header of {len(data)} bytes ends inside its fields") from None
    if n < 1 or 16 + n > len(data) or data[15 + n] != 0:
        raise CdrError(f"Header of {len(data)} bytes holds no NUL-terminated frame_id of {n} bytes")
    return sec * 1_000_000_000 + nanosec, data[16:15 + n].decode("utf-8", errors="replace")


def _string(text: str) -> bytes:
    raw = text.encode("utf-8") + b"\x00"
    return struct.pack("<I", len(raw)) + raw


def _stamp(t_ns: int) -> tuple[int, int]:
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return sec, nanosec


class _Template:
    """A message's bytes with its variable fields at fixed offsets: encoding is a few ``pack_into``."""

    def __init__(self):
        self._buf = bytearray(_LE)
        self.offsets: dict[str, int] = {}

    def pad(self, size: int) -> None:
        self._buf += bytes(_align(len(self._buf), size) - len(self._buf))

    def raw(self, data: bytes, align: int = 4) -> None:
        self.pad(align)
        self._buf += data

    def field(self, name: str, fmt: str) -> None:
        size = struct.calcsize("<" + fmt)
        self.pad(min(size, 8))
        self.offsets[name] = len(self._buf)
        self._buf += bytes(size)

    def buffer(self) -> bytearray:
        return self._buf


class JointStateEncoder:
    """Serialized ``sensor_msgs/JointState`` of one named coordinate (the rig's strain and command messages).

    ``position`` and ``effort`` each hold one value or none, velocity none; frame id and name are
    fixed per encoder. ``encode(t_ns, position, effort)`` returns the bytes.
    """

    def __init__(self, frame_id: str, name: str, position: bool = True, effort: bool = True):
        t = _Template()
        t.field("stamp", "iI")
        t.raw(_string(frame_id))
        t.raw(struct.pack("<I", 1) + _string(name))
        for present, field in ((position, "position"), (False, "velocity"), (effort, "effort")):
            t.raw(struct.pack("<I", 1 if present else 0))
            if present:
                t.field(field, "d")
        self._buf = t.buffer()
        self._at = t.offsets
        self.frame_id, self.name = frame_id, name

    def encode(self, t_ns: int, position: float | None = None, effort: float | None = None) -> bytes:
        """The message stamped ``t_ns`` with these values (a field this encoder has must be given)."""
        buf, at = self._buf, self._at
        struct.pack_into("<iI", buf, 4, *_stamp(t_ns))
        if "position" in at:
            struct.pack_into("<d", buf, at["position"], position)
        if "effort" in at:
            struct.pack_into("<d", buf, at["effort"], effort)
        return bytes(buf)


class _StampedVector:
    """Header + float64 fields (AccelStamped: 6, Vector3Stamped: 3), one encoder per frame id."""

    count = 3

    def __init__(self, frame_id: str):
        t = _Template()
        t.field("stamp", "iI")
        t.raw(_string(frame_id))
        t.field("values", "d" * self.count)
        self._buf = t.buffer()
        self._values = t.offsets["values"]
        self.frame_id = frame_id


class AccelStampedEncoder(_StampedVector):
    """Serialized ``geometry_msgs/AccelStamped`` with only ``accel.linear.z`` set (the base accelerometer)."""

    count = 6

    def encode(self, t_ns: int, accel_z: float) -> bytes:
        """The message stamped ``t_ns``, ``accel.linear.z = accel_z`` (m/s^2), every other component 0."""
        buf = self._buf
        struct.pack_into("<iI", buf, 4, *_stamp(t_ns))
        struct.pack_into("<d", buf, self._values + 16, accel_z)
        return bytes(buf)


class Vector3StampedEncoder(_StampedVector):
    """Serialized ``geometry_msgs/Vector3Stamped`` (the controllers' power message)."""

    def encode(self, t_ns: int, x: float, y: float, z: float) -> bytes:
        """The message stamped ``t_ns`` with ``vector = (x, y, z)``."""
        buf = self._buf
        struct.pack_into("<iI", buf, 4, *_stamp(t_ns))
        struct.pack_into("<ddd", buf, self._values, x, y, z)
        return bytes(buf)


class HeaderEncoder:
    """Serialized ``std_msgs/Header`` with a fixed frame id (the recorder's sample acknowledgements)."""

    def __init__(self, frame_id: str):
        self._tail = _string(frame_id)
        self.frame_id = frame_id

    def encode(self, t_ns: int) -> bytes:
        """The header stamped ``t_ns``."""
        return _LE + struct.pack("<iI", *_stamp(t_ns)) + self._tail


def encode_clock(t_ns: int) -> bytes:
    """Serialized ``rosgraph_msgs/Clock`` at ``t_ns``."""
    return _LE + struct.pack("<iI", *_stamp(t_ns))
