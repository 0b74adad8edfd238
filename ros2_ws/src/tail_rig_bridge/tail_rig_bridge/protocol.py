"""The wire protocol between the rig bridge and a real-time target (UDP, binary, versioned; ROS-free).

One datagram per sample block (here: one sample per block), little endian, a fixed 32-byte header
and then the payload::

    offset size type     field
    0      4    bytes    magic b"TTRB" (twin-tail rig bridge)
    4      2    uint16   protocol version (PROTOCOL_VERSION = 1)
    6      1    uint8    kind: 1 SAMPLE (target -> bridge), 2 COMMAND, 3 HELLO, 4 SEGMENT (bridge -> target)
    7      1    uint8    reserved, 0
    8      8    uint64   session hash: the first 8 bytes of SHA-256 of the session id's UTF-8 text, read as
                         a little-endian uint64 (:func:`session_hash`); 0 = a target not yet bound to a session
    16     8    uint64   sample counter: SAMPLE: the target's sample number (its hardware clock);
                         COMMAND: the sample this command answers; SEGMENT: the segment's index; HELLO: 0
    24     4    uint32   status bits (per kind, below)
    28     2    uint16   channel count n (SAMPLE: 5, COMMAND: 2, HELLO and SEGMENT: 0)
    30     2    uint16   payload bytes after the channels (SEGMENT: the JSON text's length; else 0)
    32     4n   float32  raw channel values (SAMPLE: volts at the ADC; COMMAND: volts at the DAC)
    32+4n  m    bytes    SEGMENT only: the excitation segment's JSON (tail_common.segments), UTF-8

SAMPLE channels (raw volts; the bridge converts them with the calibration, :mod:`.calibration`):
0 right gage conditioner output, 1 left gage conditioner output, 2 base accelerometer output,
3 right excitation-force monitor, 4 left excitation-force monitor.
SAMPLE status bits: ``LATE_COMMAND`` (bit 0: no command for the previous sample had arrived when the
target needed it; it held its last output), ``OUTPUT_CLIPPED`` (bit 1: an amplifier clipped), ``OVERRANGE``
(bit 2: an input at its full scale), ``OUTPUTS_DISABLED`` (bit 3: the target drives 0 V).

COMMAND channels: 0 right, 1 left PZT amplifier input (DAC volts = PZT volts / amplifier gain).
COMMAND status bits: ``ARMED`` (bit 0: outputs enabled; clear: the target must drive 0 V),
``RIGHT_VALID`` (bit 1), ``LEFT_VALID`` (bit 2): which channels carry a value for this sample (each tail's
controller answers on its own; a channel not valid in any datagram for a sample is late at the target).

Choices the issue leaves open, named: float32 channels (a 24-bit ADC word fits exactly, and a datagram
stays small); the session as a 64-bit hash (a target needs no string handling; two session ids collide
with probability 2^-64); one sample per datagram (the lowest latency; ``sample block`` of the issue);
segments travel in the same protocol so that an emulated target can run the excitation generator's
program (a real rig may drive its shaker otherwise).

Decoding never raises anything but :class:`ProtocolError` (one line; ``reason`` one of
:data:`REASONS`), whatever the bytes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import struct

from tail_common.errors import TestbedError

__all__ = ["PROTOCOL_VERSION", "MAGIC", "HEADER", "SAMPLE", "COMMAND", "HELLO", "SEGMENT", "SAMPLE_CHANNELS",
           "COMMAND_CHANNELS", "LATE_COMMAND", "OUTPUT_CLIPPED", "OVERRANGE", "OUTPUTS_DISABLED", "ARMED",
           "RIGHT_VALID", "LEFT_VALID", "VALID_BITS", "REASONS", "MAX_DATAGRAM_BYTES", "ProtocolError",
           "Datagram", "session_hash", "encode_sample", "encode_command", "encode_hello", "encode_segment",
           "decode"]

MAGIC = b"TTRB"
PROTOCOL_VERSION = 1
HEADER = struct.Struct("<4sHBBQQIHH")
SAMPLE, COMMAND, HELLO, SEGMENT = 1, 2, 3, 4
KIND_NAMES = {SAMPLE: "sample", COMMAND: "command", HELLO: "hello", SEGMENT: "segment"}
#: Channels per kind (fixed in version 1).
CHANNELS = {SAMPLE: 5, COMMAND: 2, HELLO: 0, SEGMENT: 0}
SAMPLE_CHANNELS = ("gage_right_v", "gage_left_v", "accelerometer_v", "force_right_v", "force_left_v")
COMMAND_CHANNELS = ("pzt_right_dac_v", "pzt_left_dac_v")
LATE_COMMAND, OUTPUT_CLIPPED, OVERRANGE, OUTPUTS_DISABLED = 1, 2, 4, 8
ARMED, RIGHT_VALID, LEFT_VALID = 1, 2, 4
#: COMMAND validity bit of each tail, in the order of ``tail_common.parameters.TAILS``.
VALID_BITS = (RIGHT_VALID, LEFT_VALID)
#: Largest datagram either side sends or accepts (an IPv4 UDP payload without fragmentation trouble on loopback).
MAX_DATAGRAM_BYTES = 60000
#: Why a datagram was refused (for counting).
REASONS = ("short", "magic", "version", "kind", "length", "value", "session")


class ProtocolError(TestbedError, ValueError):
    """A datagram that is not one of ours (one line); ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


@dataclasses.dataclass(frozen=True)
class Datagram:
    """A decoded datagram: the header's fields, the raw channel values and a segment's JSON text."""

    kind: int
    session: int
    counter: int
    status: int
    values: tuple[float, ...] = ()
    text: str = ""


def session_hash(session_id: str) -> int:
    """The 64-bit session field of a session id (module docstring); never 0."""
    value = int.from_bytes(hashlib.sha256(session_id.encode("utf-8")).digest()[:8], "little")
    return value or 1


def _pack(kind: int, session: int, counter: int, status: int, values=(), payload: bytes = b"") -> bytes:
    n = CHANNELS[kind]
    if len(values) != n:
        raise ValueError(f"a {KIND_NAMES[kind]} datagram has {n} channels, got {len(values)}")
    header = HEADER.pack(MAGIC, PROTOCOL_VERSION, kind, 0, session, counter, status, n, len(payload))
    return header + struct.pack(f"<{n}f", *values) + payload


def encode_sample(session: int, counter: int, status: int, values) -> bytes:
    """A SAMPLE datagram: the target's sample ``counter`` with its 5 raw channel values (V)."""
    return _pack(SAMPLE, session, counter, status, values)


def encode_command(session: int, counter: int, status: int, values) -> bytes:
    """A COMMAND datagram answering sample ``counter``: the 2 DAC voltages, ``status`` its ARMED/VALID bits."""
    return _pack(COMMAND, session, counter, status, values)


def encode_hello(session: int) -> bytes:
    """A HELLO datagram: binds an unbound target to ``session``."""
    return _pack(HELLO, session, 0, 0)


def encode_segment(session: int, index: int, text: str) -> bytes:
    """A SEGMENT datagram: excitation segment ``index`` as its JSON text; ValueError if it does not fit."""
    payload = text.encode("utf-8")
    if HEADER.size + len(payload) > MAX_DATAGRAM_BYTES:
        raise ValueError(f"segment {index} is {len(payload)} bytes of JSON, more than a datagram holds "
                         f"({MAX_DATAGRAM_BYTES - HEADER.size}); shorten the generator's segments")
    return _pack(SEGMENT, session, index, 0, (), payload)


def decode(data, session: int | None = None) -> Datagram:
    """Decode one datagram; with ``session``, refuse another session's (a target's 0 included).

    Raises :class:`ProtocolError` -- and nothing else -- for anything that is not a well-formed
    datagram of this protocol version.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError("short", f"a datagram must be bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) < HEADER.size:
        raise ProtocolError("short", f"datagram of {len(data)} bytes is shorter than the {HEADER.size}-byte header")
    magic, version, kind, _reserved, sess, counter, status, n, extra = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError("magic", f"datagram does not start with {MAGIC!r} (got {magic!r}): not this protocol")
    if version != PROTOCOL_VERSION:
        raise ProtocolError("version", f"datagram of protocol version {version}; this bridge speaks version "
                            f"{PROTOCOL_VERSION}: update the target or the bridge")
    if kind not in CHANNELS:
        raise ProtocolError("kind", f"datagram of unknown kind {kind}; known: "
                            + ", ".join(f"{k} {v}" for k, v in KIND_NAMES.items()))
    if n != CHANNELS[kind] or (extra and kind != SEGMENT) or len(data) != HEADER.size + 4 * n + extra:
        raise ProtocolError("length", f"{KIND_NAMES[kind]} datagram of {len(data)} bytes with {n} channels and "
                            f"{extra} payload bytes; expected {CHANNELS[kind]} channels "
                            f"({HEADER.size + 4 * CHANNELS[kind]} bytes{' + the JSON' if kind == SEGMENT else ''})")
    values = struct.unpack_from(f"<{n}f", data, HEADER.size)
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError("value", f"{KIND_NAMES[kind]} datagram {counter} carries a non-finite channel value")
    text = ""
    if kind == SEGMENT:
        try:
            text = data[HEADER.size:].decode("utf-8")
        except UnicodeDecodeError:
            raise ProtocolError("value", f"segment datagram {counter} is not UTF-8 text") from None
    if session is not None and sess != session:
        raise ProtocolError("session", f"{KIND_NAMES[kind]} datagram of session {sess:#018x}, not this bridge's "
                            f"{session:#018x}: another graph's target (or an unbound one) on this address")
    return Datagram(kind, sess, counter, status, tuple(values), text)
