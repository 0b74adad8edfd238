"""Crash-safe rosbag2 writer: MCAP segments as Jazzy writes them, fed from a bounded queue by a thread.

ROS-free: the recorder node (:mod:`.bag_recorder`) only hands it serialized
messages; benchmarks and tests drive it directly.

Bag layout (rosbag2 version 9, MCAP storage: what Jazzy's ``ros2 bag record
--max-bag-duration`` writes)::

    <bag>/metadata.yaml                  rewritten atomically after every closed segment
    <bag>/<bag>_0.mcap                   closed segments: complete, indexed MCAP files
    <bag>/<bag>_1.mcap
    <bag>/.open/<bag>_2/<bag>_2.mcap     the segment being written (moved up when it closes)

Each segment is one MCAP file (:mod:`.mcap_file`: the records Jazzy's
rosbag2 MCAP storage writes, ``topic_type_hash`` on every channel, the
``rosbag2`` metadata record) written in a staging directory; closing it writes
the MCAP summary and footer, fsyncs it and moves the file up with an atomic
rename, then ``metadata.yaml`` is replaced (temp file, fsync, rename) to list
it. So at every instant ``metadata.yaml`` lists exactly the segments that are
complete on disk.

Each file stands on its own (a tool that reads only the MCAP file, with no
metadata.yaml, still finds the experiment):

* its ``rosbag2`` metadata record holds the bag's metadata for that file
  (``ros_distro``, QoS, type hashes, and ``custom_data``: the experiment
  metadata as in metadata.yaml, the recording record with that file's state).
  Choice: the record describes its own file (files, counts, times), as rosbags
  writes it and ``ros2 bag reindex`` rebuilds it, not the whole bag so far as
  rosbag2 does; with 1-s segments a whole-bag record in every file would grow
  with the square of the recording's length. For the same reason the copies
  inside the files leave out the recording record's ``segment_crc32`` map
  (the CRCs of all earlier files), which only metadata.yaml carries;
* the same ``custom_data`` is also the last message of the file, on
  :data:`BAG_METADATA_TOPIC` (``std_msgs/String``, JSON of schema
  :data:`BAG_METADATA_SCHEMA`), logged at the segment's last bag time: tools
  that copy messages only (``rosbags-convert``, which writes
  ``custom_data: null``, or ``ros2 bag convert``) keep it, and the reader
  falls back on it when a bag's metadata.yaml has no experiment metadata.
  These messages are the writer's own: not in ``received``/``written``, but in
  the files' and metadata.yaml's message counts (they are in the files).

``custom_data["wall_clock_start"]`` is the wall-clock (UTC, ISO 8601) time the
writer was created: under sim time the bag's own ``starting_time`` is rig time
(from 0, so a rosbag2 tool shows a date in 1970), and this is when it was
recorded.

``compression="zstd"`` compresses every MCAP chunk with zstd (rosbag2's MCAP
chunk compression, see :mod:`.mcap_file`); its cost is measured in
``benchmarks/bag_throughput.py``.

What a crash (SIGKILL, power loss) leaves: every closed segment, readable
by rosbags, the ``mcap`` package and ``ros2 bag``, listed in metadata.yaml
(whose ``custom_data`` still says ``"state": "recording"``); the open
segment's partial file under ``.open/`` (the MCAP writer keeps the current
chunk in memory, so it holds at most the chunks already flushed, and no
index) is listed nowhere and read by nobody. The loss is the open segment
plus whatever was still queued: a segment is closed when its messages span
``segment_duration_s`` of bag time or it has been open that long in wall
time, whichever comes first, so at most about ``segment_duration_s`` of
data is lost (the queue is empty in steady state; its depth is counted).

Timestamps (the bag's log time, which players replay by):

* ``timestamps="header"`` (default): a message whose type starts with a
  ``std_msgs/Header`` (and ``rosgraph_msgs/Clock``) is logged at its own
  stamp, read from the first 8 bytes of its CDR payload (no deserialization);
  on the rig that is the sample time t_k, so the bag's time axis is rig time,
  exact and deterministic. Any other message is logged at the latest stamp
  seen before it (the rig time at which it arrived); messages that arrive
  before any stamp wait for the first one. Types that start with a bare
  ``builtin_interfaces/Time`` (ParameterEvent, Log) carry their node's clock,
  often wall time, and are treated as unstamped.
* ``timestamps="receive"``: the caller gives each message's receive time (the
  recorder's clock, as ``ros2 bag record`` does); made strictly increasing
  (by at most a few ns) so the order of equal times survives reading.

The queue is a ``collections.deque`` bounded by ``queue_capacity``: ``put``
never blocks and never waits for the disk; a message that finds the queue
full is dropped and counted (``dropped``), which a healthy run never shows.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import os
import pathlib
import shutil
import struct
import threading
import time
import zlib
from typing import Mapping, Sequence

import yaml
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore

from tail_common.errors import BagError

from .mcap_file import COMPRESSIONS, McapFileWriter
from .metadata import iso_utc

__all__ = [
    "BagWriter",
    "WriterStats",
    "ROSBAG2_VERSION",
    "OPEN_DIR",
    "RECORDING_KEY",
    "RECORDING_SCHEMA",
    "TIMESTAMP_MODES",
    "COMPRESSIONS",
    "BAG_METADATA_TOPIC",
    "BAG_METADATA_SCHEMA",
    "WALL_CLOCK_START_KEY",
    "typestore",
    "is_stamped_type",
    "header_stamp_ns",
    "segment_file_name",
    "file_crc32",
]

ROSBAG2_VERSION = 9
OPEN_DIR = ".open"
#: custom_data key of the recording's own record (state, counters, settings), JSON.
RECORDING_KEY = "tail_testbed.recording"
RECORDING_SCHEMA = "tail_testbed_recording/1"
TIMESTAMP_MODES = ("header", "receive")
#: Topic of the writer's own message closing every segment: the bag's custom_data (module docstring).
BAG_METADATA_TOPIC = "/tail_testbed/bag_metadata"
BAG_METADATA_SCHEMA = "tail_testbed_bag_metadata/1"
#: custom_data key of the wall-clock start (UTC, ISO 8601, microseconds).
WALL_CLOCK_START_KEY = "wall_clock_start"
_STAMPED_FIRST_FIELDS = {"std_msgs/msg/Header"}
_STAMPED_TYPES = {"rosgraph_msgs/msg/Clock"}
#: Messages written per batch; after each batch the writer thread re-checks the wall-clock split and
#: releases the GIL (``time.sleep(0)``), so a backlog never holds up an executor thread in the same
#: process for more than a batch (by default Python would switch threads only every 5 ms).
_BATCH = 50
_IDLE_SLEEP_S = 0.002
#: libyaml's emitter when PyYAML has it (about 10x faster; metadata.yaml is rewritten every segment).
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


_TYPESTORE = None


def typestore():
    """rosbags' ROS 2 Jazzy type store: message definitions and RIHS01 hashes of common_interfaces."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def is_stamped_type(msgtype: str) -> bool:
    """True if messages of ``msgtype`` start with a Header (or are a Clock): their stamp is the log time."""
    if msgtype in _STAMPED_TYPES:
        return True
    fields = typestore().fielddefs.get(msgtype)
    if not fields or not fields[1]:
        return False
    first_type = fields[1][0][1]
    return first_type[1] in _STAMPED_FIRST_FIELDS


def header_stamp_ns(data: bytes | memoryview) -> int | None:
    """Stamp (ns) of a CDR message that starts with a Header or Time; None if it cannot be one.

    CDR: 4 bytes of encapsulation (byte 1 is 1 for little endian), then
    ``int32 sec`` and ``uint32 nanosec``.
    """
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec


def segment_file_name(bag_name: str, index: int) -> str:
    """File name of segment ``index`` (rosbag2's split naming: ``<bag>_<index>.mcap``)."""
    return f"{bag_name}_{index}.mcap"


@dataclasses.dataclass
class _Topic:
    id: int
    name: str
    msgtype: str
    offered_qos: tuple
    type_hash: str
    msgdef: str
    stamped: bool
    count: int = 0


@dataclasses.dataclass
class _Segment:
    index: int
    staging: pathlib.Path
    writer: McapFileWriter
    opened_wall: float
    first_ns: int
    connections: dict = dataclasses.field(default_factory=dict)
    counts: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    min_ns: int = 2**63 - 1
    max_ns: int = 0


@dataclasses.dataclass(frozen=True)
class WriterStats:
    """Counters of a writer: messages accepted, dropped (queue full), written to closed segments."""

    received: int
    dropped: int
    written: int
    segments: int
    max_queue_depth: int


class BagWriter:
    """Writes a split MCAP rosbag2 bag from serialized messages; see the module docstring.

    Parameters
    ----------
    path : bag directory to create; it must not exist (nothing is ever overwritten)
    timestamps : ``"header"`` or ``"receive"`` (module docstring)
    segment_duration_s : close a segment after this much bag time or wall time
    queue_capacity : messages the queue holds before ``put`` drops (and counts)
    custom_data : initial ``custom_data`` entries (string values)
    compression : MCAP chunk compression, ``"none"`` or ``"zstd"`` (module docstring)
    ros_distro : ``ros_distro`` written to metadata.yaml
    fsync : fsync closed segments and metadata (survives power loss, not only a crash)
    clock : monotonic seconds the wall-clock split reads (injectable: tests control it; default ``time.monotonic``)
    """

    def __init__(self, path: str | os.PathLike, *, timestamps: str = "header", segment_duration_s: float = 1.0,
                 queue_capacity: int = 1_000_000, custom_data: Mapping[str, str] | None = None,
                 ros_distro: str = "jazzy", fsync: bool = True, clock=time.monotonic, compression: str = "none"):
        self.path = pathlib.Path(path)
        if timestamps not in TIMESTAMP_MODES:
            raise BagError(f"timestamps = {timestamps!r}; accepted: {', '.join(TIMESTAMP_MODES)}")
        if not (segment_duration_s > 0 and math.isfinite(segment_duration_s)):
            raise BagError(f"segment_duration_s = {segment_duration_s!r} must be > 0")
        if queue_capacity < 1:
            raise BagError(f"queue_capacity = {queue_capacity!r} must be >= 1")
        if compression not in COMPRESSIONS:
            raise BagError(f"compression = {compression!r}; accepted: {', '.join(COMPRESSIONS)}")
        if self.path.exists():
            raise BagError(f"bag {self.path} exists already; choose a new path (nothing was overwritten)")
        try:
            self.path.mkdir(parents=True)
        except OSError as err:
            raise BagError(f"cannot create bag {self.path}: {err.strerror or err}") from None
        self.name = self.path.name
        self.timestamps = timestamps
        self.segment_duration_s = float(segment_duration_s)
        self._segment_ns = int(round(segment_duration_s * 1e9))
        self.queue_capacity = int(queue_capacity)
        self.ros_distro = ros_distro
        self.compression = compression
        self._fsync = fsync
        self._clock = clock
        self._queue: collections.deque = collections.deque()
        self._topics: dict[int, _Topic] = {}
        self._topic_ids: dict[str, int] = {}
        self._lock = threading.Lock()
        self._custom: dict[str, str] = dict(custom_data or {})
        self._metadata_dirty = False
        self._files: list[dict] = []
        self._segment: _Segment | None = None
        self._next_index = 0
        self._latest_ns: int | None = None
        self._last_given_ns = -1
        self._pending: list = []
        self._accepting = True
        self._closing = False
        self._closed = False
        self.received = 0
        self.dropped = 0
        self.written = 0
        self.max_queue_depth = 0
        #: True while a segment is being closed (a crash now also loses that segment).
        self.closing = False
        self.error: BaseException | None = None
        self.wall_clock_start_ns = time.time_ns()
        self.wall_clock_stop_ns: int | None = None
        self._custom[WALL_CLOCK_START_KEY] = iso_utc(self.wall_clock_start_ns)
        self._metadata_topic = self._new_topic(BAG_METADATA_TOPIC, "std_msgs/msg/String", (), None)
        self._write_metadata("recording")
        self._thread = threading.Thread(target=self._run, name=f"bag writer {self.name}", daemon=True)
        self._thread.start()

    # -- producer side (any thread, never blocks) ---------------------------------------------
    def add_topic(self, name: str, msgtype: str, offered_qos: Sequence[Qos] = (), type_hash: str | None = None) -> int:
        """Register a topic (once; its QoS is frozen from then on); returns the id ``put`` takes."""
        if name == BAG_METADATA_TOPIC:
            raise BagError(f"topic {name} is the bag writer's own (its metadata in every file); it cannot be recorded")
        with self._lock:
            if name in self._topic_ids:
                topic = self._topics[self._topic_ids[name]]
                if topic.msgtype != msgtype:
                    raise BagError(f"topic {name} is already recorded as {topic.msgtype}, not {msgtype}")
                return topic.id
            return self._new_topic(name, msgtype, offered_qos, type_hash).id

    def _new_topic(self, name: str, msgtype: str, offered_qos: Sequence[Qos], type_hash: str | None) -> _Topic:
        """Enter a new topic (the caller holds the lock or is the constructor)."""
        store = typestore()
        if msgtype not in store.fielddefs:
            raise BagError(f"topic {name}: type {msgtype} has no message definition in rosbags' Jazzy "
                           "type store; it cannot be recorded")
        msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
        known_hash = store.hash_rihs01(msgtype)
        if type_hash and type_hash != known_hash:
            raise BagError(f"topic {name}: type {msgtype} has hash {type_hash} on the graph but {known_hash} "
                           "in rosbags' Jazzy definitions; refusing to embed a mismatched definition")
        topic = _Topic(len(self._topics) + 1, name, msgtype, tuple(offered_qos), known_hash, msgdef,
                       is_stamped_type(msgtype))
        self._topics[topic.id] = topic
        self._topic_ids[name] = topic.id
        self._metadata_dirty = True
        return topic

    def topic_id(self, name: str) -> int | None:
        """Id of a registered topic, or None."""
        return self._topic_ids.get(name)

    def put(self, topic_id: int, data: bytes, t_ns: int | None = None) -> bool:
        """Queue one serialized message; False (and counted as dropped) if the queue is full or closed.

        ``t_ns`` is required with ``timestamps="receive"`` and ignored with ``"header"``.
        """
        queue = self._queue
        depth = len(queue)
        if depth >= self.queue_capacity or not self._accepting or self.error is not None:
            self.dropped += 1
            return False
        queue.append((topic_id, t_ns, data))
        self.received += 1
        if depth >= self.max_queue_depth:
            self.max_queue_depth = depth + 1
        return True

    def set_custom_data(self, key: str, value: str) -> None:
        """Set a ``custom_data`` entry; metadata.yaml is rewritten soon (and at every segment close)."""
        if not isinstance(value, str):
            raise BagError(f"custom_data {key!r} must be a string")
        with self._lock:
            self._custom[key] = value
            self._metadata_dirty = True

    @property
    def latest_stamp_ns(self) -> int | None:
        """Latest header stamp the writer thread has handled (``timestamps="header"``), or None."""
        return self._latest_ns

    @property
    def open_segment_messages(self) -> int:
        """Messages in the open segment (what a crash now would lose besides the queue)."""
        seg = self._segment
        return sum(seg.counts.values()) if seg is not None else 0

    @property
    def queue_depth(self) -> int:
        """Messages waiting for the writer thread."""
        return len(self._queue)

    def stats(self) -> WriterStats:
        """Current counters."""
        return WriterStats(self.received, self.dropped, self.written, len(self._files), self.max_queue_depth)

    def close(self) -> WriterStats:
        """Stop accepting, write everything queued, close the last segment and the metadata (idempotent).

        Raises :class:`BagError` if the writer thread failed (e.g. the disk is full).
        """
        if not self._closed:
            self._accepting = False
            self._closing = True
            self._thread.join()
            self._closed = True
            if self.error is None:
                try:
                    self._write_metadata("closed")
                    shutil.rmtree(self.path / OPEN_DIR, ignore_errors=True)
                except OSError as err:
                    self.error = err
        if self.error is not None:
            raise BagError(f"bag {self.path}: writing failed: {self.error}") from None
        return self.stats()

    # -- writer thread -------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            queue = self._queue
            while True:
                if queue:
                    for _ in range(min(len(queue), _BATCH)):
                        self._write(*queue.popleft())
                    self._split_by_wall_clock()
                    time.sleep(0)
                    continue
                if self._closing:
                    break
                self._split_by_wall_clock()
                if self._metadata_dirty:
                    self._write_metadata("recording")
                time.sleep(_IDLE_SLEEP_S)
            while queue:
                self._write(*queue.popleft())
            self._flush_pending(0)
            self.wall_clock_stop_ns = time.time_ns()
            if self._segment is None and self._files:
                # The last segment was closed already (by the wall clock): one more, holding only the
                # metadata message, so that the files alone also say the recording stopped cleanly.
                self._open_segment(max(f["start_ns"] + f["duration_ns"] for f in self._files))
            self._close_segment(final=True)
        except BaseException as err:  # reported at once by the node (``error``), and by close()
            self.error = err
            self._queue.clear()

    def _write(self, topic_id: int, t_ns: int | None, data: bytes) -> None:
        topic = self._topics[topic_id]
        if self.timestamps == "receive":
            t_ns = max(int(t_ns), self._last_given_ns + 1)
            self._last_given_ns = t_ns
        else:
            stamp = header_stamp_ns(data) if topic.stamped else None
            if stamp is None:
                if self._latest_ns is None:
                    self._pending.append((topic, data))
                    return
                t_ns = self._latest_ns
            else:
                if self._latest_ns is None:
                    self._flush_pending(stamp)
                t_ns = stamp
                if self._latest_ns is None or stamp > self._latest_ns:
                    self._latest_ns = stamp
        self._append(topic, t_ns, data)

    def _flush_pending(self, t_ns: int) -> None:
        pending, self._pending = self._pending, []
        for topic, data in pending:
            self._append(topic, t_ns, data)

    def _append(self, topic: _Topic, t_ns: int, data: bytes) -> None:
        seg = self._segment
        if seg is not None and t_ns - seg.first_ns >= self._segment_ns:
            self._close_segment()
            seg = None
        if seg is None:
            seg = self._open_segment(t_ns)
        self._append_to(seg, topic, t_ns, data)

    def _append_to(self, seg: _Segment, topic: _Topic, t_ns: int, data: bytes) -> None:
        conn = seg.connections.get(topic.id)
        if conn is None:
            conn = seg.writer.add_channel(topic.name, topic.msgtype, topic.msgdef, topic.type_hash,
                                          dump_qos_v9(list(topic.offered_qos)))
            seg.connections[topic.id] = conn
        seg.writer.write(conn, t_ns, data)
        seg.counts[topic.id] += 1
        if t_ns < seg.min_ns:
            seg.min_ns = t_ns
        if t_ns > seg.max_ns:
            seg.max_ns = t_ns

    def _split_by_wall_clock(self) -> None:
        seg = self._segment
        if seg is not None and self._clock() - seg.opened_wall >= self.segment_duration_s:
            self._close_segment()

    def _open_segment(self, first_ns: int) -> _Segment:
        index = self._next_index
        self._next_index += 1
        stem = segment_file_name(self.name, index)[: -len(".mcap")]
        staging = self.path / OPEN_DIR / stem
        staging.mkdir(parents=True)
        writer = McapFileWriter(staging / segment_file_name(self.name, index), self.compression)
        self._segment = _Segment(index, staging, writer, self._clock(), first_ns)
        return self._segment

    def _close_segment(self, final: bool = False) -> None:
        """Finish the open segment and list it; a crash inside this (the file's close, some ms) loses it too.

        The segment's last message is the bag's custom_data (on
        :data:`BAG_METADATA_TOPIC`) and its ``rosbag2`` record the file's
        metadata (module docstring); ``final`` (the clean stop's last segment)
        marks both ``"state": "closed"``. The file is moved up as soon as it is
        complete and fsynced before metadata.yaml lists it, so metadata.yaml
        never names a file that a power loss could leave incomplete.
        """
        seg, self._segment = self._segment, None
        if seg is None:
            return
        self.closing = True
        name = segment_file_name(self.name, seg.index)
        put = sum(seg.counts.values())  # messages put (not the metadata message)
        state = "closed" if final else "recording"
        with self._lock:
            custom = dict(self._custom)
        custom[RECORDING_KEY] = self._recording_record(state, len(self._files) + 1, self.written + put,
                                                       with_crcs=False)
        meta = self._metadata_topic
        self._append_to(seg, meta, seg.max_ns if seg.counts else seg.first_ns, _string_cdr(json.dumps(
            {"schema": BAG_METADATA_SCHEMA, "segment": seg.index, "ros_distro": self.ros_distro,
             "custom_data": custom}, sort_keys=True)))
        entry = {"path": name, "start_ns": seg.min_ns, "duration_ns": seg.max_ns - seg.min_ns,
                 "message_count": put + 1}
        topics = [dataclasses.replace(self._topics[i], count=n) for i, n in sorted(seg.counts.items())]
        seg.writer.close(_yaml_text(self._bag_information(topics, [entry], custom)))
        os.replace(seg.staging / name, self.path / name)
        if self._fsync:
            _fsync_file(self.path / name)
        shutil.rmtree(seg.staging)
        self._files.append({**entry, "crc32": file_crc32(self.path / name)})
        for topic_id, n in seg.counts.items():
            self._topics[topic_id].count += n
        self.written += put
        self._write_metadata("recording")
        self.closing = False

    # -- metadata.yaml -------------------------------------------------------------------------
    def _recording_record(self, state: str, closed_segments: int, written: int, with_crcs: bool = True) -> str:
        record = {
            "schema": RECORDING_SCHEMA,
            "state": state,
            "timestamps": self.timestamps,
            "segment_duration_s": self.segment_duration_s,
            "queue_capacity": self.queue_capacity,
            "compression": self.compression,
            "received": self.received,
            "dropped": self.dropped,
            "written": written,
            "max_queue_depth": self.max_queue_depth,
            "closed_segments": closed_segments,
            "wall_clock_start_ns": self.wall_clock_start_ns,
            "wall_clock_stop_ns": self.wall_clock_stop_ns,
        }
        if with_crcs:
            # The MCAP chunk CRCs cover the chunks only, not the indexes and summary a reader trusts; the
            # reader checks every closed segment's whole file against these.
            record["segment_crc32"] = {f["path"]: f["crc32"] for f in self._files}
        return json.dumps(record, sort_keys=True)

    def _write_metadata(self, state: str) -> None:
        with self._lock:
            topics = list(self._topics.values())
            custom = dict(self._custom)
            self._metadata_dirty = False
        custom[RECORDING_KEY] = self._recording_record(state, len(self._files), self.written)
        text = _yaml_text({"rosbag2_bagfile_information": self._bag_information(topics, list(self._files), custom)})
        target = self.path / "metadata.yaml"
        tmp = self.path / "metadata.yaml.tmp"
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
            if self._fsync:
                handle.flush()
                os.fsync(handle.fileno())
        os.replace(tmp, target)
        if self._fsync:
            _fsync_dir(self.path)

    def _bag_information(self, topics: list, files: list, custom: dict) -> dict:
        """The body of metadata.yaml (rosbag2 version 9) for these topics (with counts) and files."""
        if files:
            start = min(f["start_ns"] for f in files)
            end = max(f["start_ns"] + f["duration_ns"] for f in files)
        else:
            start = end = 0
        info = {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f["message_count"] for f in files),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": dump_qos_v9(list(t.offered_qos)),
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": t.count,
                }
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f["path"] for f in files],
            "files": [
                {
                    "path": f["path"],
                    "starting_time": {"nanoseconds_since_epoch": f["start_ns"]},
                    "duration": {"nanoseconds": f["duration_ns"]},
                    "message_count": f["message_count"],
                }
                for f in files
            ],
            "custom_data": custom,
            "ros_distro": self.ros_distro,
        }
        return info


def _yaml_text(document: dict) -> str:
    return yaml.dump(document, Dumper=_YAML_DUMPER, sort_keys=False, default_flow_style=False)


def _string_cdr(text: str) -> bytes:
    """CDR (little endian) of a ``std_msgs/String``."""
    return typestore().serialize_cdr(typestore().types["std_msgs/msg/String"](data=text), "std_msgs/msg/String")


def file_crc32(path: str | os.PathLike) -> str:
    """CRC-32 (zlib) of a whole file, as 8 hex digits: what the reader checks a closed segment against."""
    crc = 0
    with open(path, "rb") as handle:
        while chunk := handle.read(1 << 20):
            crc = zlib.crc32(chunk, crc)
    return f"{crc:08x}"


def _fsync_file(path: pathlib.Path) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def _fsync_dir(path: pathlib.Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
