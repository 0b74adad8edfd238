"""Offline reader: a recorded experiment as time-aligned numpy arrays plus its metadata, without a graph.

Needs no running ROS graph (rosbags and numpy; the rig's topic names and
record type come from the packages), used by the experiment summary, the
main job, identification and the tests::

    data = read_bag("bags/ch2_frequency_sweep_3p2g")
    data.t_s, data.strain_ue[:, 0]          # right tail strain at every sample instant
    data.metadata["nodes"]["/plant_simulator"]["parameters"]["rig.seed"]
    data.segments                           # the excitation program as it was played (sweep steps)

:func:`bag_info` reads only ``metadata.yaml`` and the segment indexes (cheap:
topics, counts, QoS, state, metadata); :func:`iter_messages` yields raw
``(topic, t_ns, cdr_bytes)`` in bag-time order across segments (what the
player replays); :func:`read_bag` decodes the rig's channels.

Alignment: a sample instant is a stamp seen on both tails' strain topics and
on the base accelerometer (as the live collector aligns them); a stamp
repeated on a topic (the plant re-sends unanswered samples) keeps its first
message. Each tail's voltage is the command stamped with that instant, NaN
where none was recorded. Decoding reads the values straight out of the CDR
bytes of all messages of a topic at once (numpy), after checking that every
message has the reference message's structure; any message that does not is
decoded on its own, so the fast path never changes a value.

Metadata: from metadata.yaml's ``custom_data``; a bag whose metadata.yaml has
no experiment metadata (one converted by ``rosbags-convert``, which writes
``custom_data: null`` but copies every message) gets it, and the recording
record, from the writer's own messages on
:data:`~tail_bags.writer.BAG_METADATA_TOPIC` (the one of the highest segment:
the clean stop's says ``"state": "closed"``).

After a crash the reader sees the closed segments listed in metadata.yaml:
``BagInfo.complete`` is False (the recording never reached its clean stop)
and ``BagInfo.partial_files`` names the unclosed segment left under
``.open/``, which is not read.

Integrity: the writer records a CRC-32 of every closed segment (the MCAP
chunk CRCs cover only the chunks, not the indexes and summary that a reader
trusts); :func:`bag_info` checks each segment against it and lists the ones
that differ or are missing (``BagInfo.corrupt_files``: the bag is then not
``complete``), which :func:`read_bag` leaves out (their samples are a gap;
:func:`iter_messages` raises on a damaged chunk). :func:`read_bag` also checks the sample index: every sample
instant of the rig's sample period between the first and the last must be
there, and each missing run is a gap (``BagData.gaps``, rig-time ranges in
ns; a bag with gaps is not ``BagData.complete``).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import functools
import heapq
import json
import pathlib
import struct
from typing import Iterable, Iterator

import numpy as np
import yaml
from rosbags.rosbag2 import Reader, ReaderError

from tail_common.cdr import CdrError, accel_stamped_layout, joint_state_layout
from tail_common.errors import BagError, ConfigError
from tail_common.json_documents import decode_document
from tail_common.parameters import TAILS
from tail_common.run_record import RunRecord
from tail_common.segments import decode
from tail_common.topics import BASE_ACCEL_TOPIC, SEGMENTS_TOPIC, command_topic, strain_topic

from .metadata import EXPERIMENT_KEY, decode_metadata
from .writer import BAG_METADATA_SCHEMA, BAG_METADATA_TOPIC, OPEN_DIR, RECORDING_KEY, file_crc32, typestore


def _memoize_mcap_qos() -> None:
    """Parse each distinct MCAP channel QoS record once.

    rosbags (0.11) parses every channel's ``offered_qos_profiles`` YAML with
    ruamel each time it opens an MCAP file: about 14 ms per channel here, so
    opening a 40-minute bag of 1-s segments (24 000 channel records) would
    take minutes. The records repeat from segment to segment and parsing is a
    pure function of their bytes, so the result is memoized.
    """
    from rosbags.rosbag2 import storage_mcap

    if getattr(storage_mcap.get_qos, "memoized", False):
        return
    parse = functools.lru_cache(maxsize=4096)(storage_mcap.get_qos)

    def get_qos(metadata: bytes) -> list:
        return list(parse(bytes(metadata)))

    get_qos.memoized = True
    storage_mcap.get_qos = get_qos


_memoize_mcap_qos()

__all__ = ["TopicInfo", "BagInfo", "BagData", "ParameterChange", "bag_info", "iter_messages", "read_bag",
           "json_documents", "parameter_changes", "decode_joint_states", "decode_accel_z", "describe", "sample_gaps"]


@dataclasses.dataclass(frozen=True)
class TopicInfo:
    """One recorded topic: type, message count, offered QoS profiles (rosbags ``Qos``), type hash."""

    name: str
    msgtype: str
    message_count: int
    offered_qos: tuple
    type_hash: str


@dataclasses.dataclass(frozen=True)
class BagInfo:
    """What a bag's metadata says (no messages read)."""

    path: pathlib.Path
    topics: dict
    files: tuple
    start_ns: int
    duration_ns: int
    message_count: int
    ros_distro: str
    recording: dict | None
    metadata: dict | None
    partial_files: tuple
    #: Closed segments whose bytes differ from the CRC the writer recorded, or that are missing, with why.
    corrupt_files: tuple = ()

    @property
    def complete(self) -> bool:
        """True if the recording stopped cleanly and every segment is intact (not after a crash or damage)."""
        return bool(self.recording) and self.recording.get("state") == "closed" and not self.corrupt_files


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def bag_info(path: str | pathlib.Path) -> BagInfo:
    """Open a bag's metadata and segment indexes; :class:`BagError` (one line) if missing or corrupt."""
    path = pathlib.Path(path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    if not path.is_dir() or not (path / "metadata.yaml").is_file():
        raise BagError(f"bag {path} is not a rosbag2 bag (no metadata.yaml)")
    try:
        doc = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        info = doc["rosbag2_bagfile_information"]
        custom = info.get("custom_data") or {}
        recording = json.loads(custom[RECORDING_KEY]) if RECORDING_KEY in custom else None
        metadata = decode_metadata(custom.get(EXPERIMENT_KEY))
    except (yaml.YAMLError, KeyError, TypeError, ValueError, RecursionError) as err:  # (UnicodeDecodeError too)
        raise BagError(f"bag {path}: metadata.yaml is corrupt ({_first_line(err)})") from None
    try:
        with Reader(path) as reader:
            topics = {
                c.topic: TopicInfo(c.topic, c.msgtype, c.msgcount, tuple(c.ext.offered_qos_profiles), c.digest)
                for c in reader.connections
            }
            start, duration, count = reader.start_time, reader.duration, reader.message_count
    except (ReaderError, OSError, KeyError, ValueError, struct.error) as err:
        raise BagError(f"bag {path} cannot be read: {_first_line(err)}") from None
    if recording is None and BAG_METADATA_TOPIC in topics:  # metadata.yaml not ours (a converted bag)
        recording, metadata = _metadata_from_messages(path)
    files = tuple(path / pathlib.PurePath(p).name for p in info.get("relative_file_paths", []))
    partial = tuple(sorted((path / OPEN_DIR).glob("*/*.mcap"))) if (path / OPEN_DIR).is_dir() else ()
    return BagInfo(path, topics, files, start if count else 0, max(duration - 1, 0) if count else 0, count,
                   str(info.get("ros_distro", "")), recording, metadata, partial, _corrupt_files(files, recording))


def _metadata_from_messages(path: pathlib.Path) -> tuple[dict | None, dict | None]:
    """``(recording, experiment metadata)`` from the bag's own metadata messages (module docstring)."""
    store = typestore()
    best = None
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic == BAG_METADATA_TOPIC]
            for _, _, data in reader.messages(conns):
                doc = json.loads(store.deserialize_cdr(data, "std_msgs/msg/String").data)
                if not isinstance(doc, dict) or doc.get("schema") != BAG_METADATA_SCHEMA:
                    raise ValueError(f"a {BAG_METADATA_TOPIC} message is not of schema {BAG_METADATA_SCHEMA}")
                if best is None or doc["segment"] >= best["segment"]:
                    best = doc
        if best is None:
            return None, None
        custom = best["custom_data"]
        recording = json.loads(custom[RECORDING_KEY]) if RECORDING_KEY in custom else None
        return recording, decode_metadata(custom.get(EXPERIMENT_KEY))
    except (ReaderError, OSError, KeyError, TypeError, ValueError, struct.error) as err:
        raise BagError(f"bag {path}: its {BAG_METADATA_TOPIC} messages are corrupt ({_first_line(err)})") from None


def _corrupt_files(files: tuple, recording: dict | None) -> tuple:
    """``(file, reason)`` of every listed segment that is missing or differs from its recorded CRC-32."""
    crcs = (recording or {}).get("segment_crc32") or {}
    out = []
    for file in files:
        expected = crcs.get(file.name)
        if not file.is_file():
            out.append((file, "missing"))
        elif expected is not None and file_crc32(file) != expected:
            out.append((file, f"CRC-32 mismatch (recorded {expected})"))
    return tuple(out)


def iter_messages(bag: str | pathlib.Path | BagInfo, topics: Iterable[str] | None = None,
                  start_ns: int | None = None) -> Iterator[tuple[str, int, bytes]]:
    """Raw ``(topic, t_ns, cdr_bytes)`` in bag-time order across all segments (ties keep recording order).

    ``topics=None``: every recorded topic, not the writer's own metadata messages
    (:data:`~tail_bags.writer.BAG_METADATA_TOPIC`; named in ``topics``, they are yielded).
    """
    info = bag if isinstance(bag, BagInfo) else bag_info(bag)
    wanted = set(info.topics) - {BAG_METADATA_TOPIC} if topics is None else set(topics)
    with contextlib.ExitStack() as stack:
        streams = []
        try:
            for file in info.files:
                reader = stack.enter_context(Reader(file))
                conns = [c for c in reader.connections if c.topic in wanted]
                if conns:
                    streams.append(((c.topic, t, data) for c, t, data in reader.messages(conns, start=start_ns)))
            yield from heapq.merge(*streams, key=lambda m: m[1])
        except (ReaderError, OSError, struct.error) as err:
            raise BagError(f"bag {info.path} cannot be read: {_first_line(err)}") from None


# -- decoding CDR without deserializing every message ---------------------------------------------
def _decode_fixed(datas: list[bytes], layout, names: tuple[str, ...]) -> tuple[np.ndarray, dict]:
    """Stamps (ns) and the named float fields (NaN where absent) of messages of one type."""
    n = len(datas)
    stamps = np.zeros(n, dtype=np.int64)
    values = {name: np.full(n, np.nan) for name in names}
    by_length = collections.defaultdict(list)
    for i, d in enumerate(datas):
        by_length[len(d)].append(i)
    for length, index in by_length.items():
        index = np.asarray(index)
        endian, fields, spans = layout(datas[index[0]])
        buf = np.frombuffer(b"".join(datas[i] for i in index), dtype=np.uint8).reshape(len(index), length)
        structure = np.zeros(length, dtype=bool)
        for a, b in spans:
            structure[a:b] = True
        same = (buf[:, structure] == buf[0, structure]).all(axis=1)
        rows, block = index[same], buf[same]

        def column(offset: int, dtype: str, block=block) -> np.ndarray:
            width = np.dtype(dtype).itemsize
            return np.ascontiguousarray(block[:, offset: offset + width]).view(endian + dtype)[:, 0]

        stamps[rows] = column(*fields["sec"]).astype(np.int64) * 1_000_000_000 + column(*fields["nanosec"])
        for name in names:
            if name in fields:
                values[name][rows] = column(*fields[name])
        for i in index[~same]:  # a message of another structure: decode it alone
            e, f, _ = layout(datas[i])
            sec, nanosec = struct.unpack_from(e + "iI", datas[i], 4)
            stamps[i] = sec * 1_000_000_000 + nanosec
            for name in names:
                if name in f:
                    values[name][i] = struct.unpack_from(e + "d", datas[i], f[name][0])[0]
    return stamps, values


def decode_joint_states(datas: list[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(stamp_ns, position[0], effort[0])`` of serialized JointState messages (NaN where an array is empty)."""
    stamps, values = _decode_fixed(datas, joint_state_layout, ("position", "effort"))
    return stamps, values["position"], values["effort"]


def decode_accel_z(datas: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """``(stamp_ns, accel.linear.z)`` of serialized AccelStamped messages."""
    stamps, values = _decode_fixed(datas, accel_stamped_layout, ("accel_z",))
    return stamps, values["accel_z"]


# -- the rig's channels -----------------------------------------------------------------------------
@dataclasses.dataclass
class BagData(RunRecord):
    """A recorded run: the live collector's :class:`~tail_common.run_record.RunRecord`, from a bag.

    Rows are the sample instants t_k, columns (right, left) where there are two:
    ``t_ns`` (n,) integer ns of rig time, ``strain_ue`` (n, 2),
    ``excitation_force_ue_per_s2`` (n, 2), ``base_accel_m_s2`` (n,) as published
    (SI), ``voltage_v`` (n, 2) the command answering each sample, NaN where none
    was recorded; ``t_s`` and ``base_accel_g`` as for the collector.

    Attributes
    ----------
    info : the bag's :class:`BagInfo` (topics, state, metadata)
    segments : the excitation segments the generator published, in order
    """

    info: BagInfo
    segments: tuple
    #: Missing sample instants, as (first missing, last missing) rig-time ranges in ns (inclusive).
    gaps: tuple = ()

    @property
    def complete(self) -> bool:
        """True if the recording stopped cleanly, every segment is intact and no sample is missing."""
        return self.info.complete and not self.gaps

    @property
    def metadata(self) -> dict | None:
        """The experiment metadata stored in the bag (see :mod:`.bag_metadata`)."""
        return self.info.metadata

    @property
    def channels(self) -> dict[str, np.ndarray]:
        """Every aligned channel by name (``right_strain_ue``, ..., ``base_accel_m_s2``), each (n,)."""
        out = {}
        for i, tail in enumerate(TAILS):
            out[f"{tail}_strain_ue"] = self.strain_ue[:, i]
            out[f"{tail}_excitation_force_ue_per_s2"] = self.excitation_force_ue_per_s2[:, i]
            out[f"{tail}_voltage_v"] = self.voltage_v[:, i]
        out["base_accel_m_s2"] = self.base_accel_m_s2
        return out


def read_bag(path: str | pathlib.Path) -> BagData:
    """Load a bag's rig channels, time-aligned, and its metadata; :class:`BagError` if it has no rig samples."""
    info = bag_info(path)
    strain = {t: strain_topic(t) for t in TAILS}
    command = {t: command_topic(t) for t in TAILS}
    needed = [*strain.values(), BASE_ACCEL_TOPIC]
    missing = [t for t in needed if t not in info.topics]
    if missing:
        raise BagError(f"bag {info.path} holds no rig samples: topic {missing[0]} was not recorded")
    raw: dict[str, list[bytes]] = collections.defaultdict(list)
    wanted = {*needed, *command.values(), SEGMENTS_TOPIC}
    corrupt = {file for file, _ in info.corrupt_files}
    try:
        for file in info.files:  # a corrupt segment is left out: its samples are a gap
            if file in corrupt:
                continue
            with Reader(file) as reader:
                conns = [c for c in reader.connections if c.topic in wanted]
                for conn, _, data in reader.messages(conns):
                    raw[conn.topic].append(data)
    except (ReaderError, OSError, struct.error) as err:
        raise BagError(f"bag {info.path} cannot be read: {_first_line(err)}") from None

    try:
        columns = {t: decode_joint_states(raw[strain[t]]) for t in TAILS}
        accel_stamps, accel = decode_accel_z(raw[BASE_ACCEL_TOPIC])
        commands = {t: decode_joint_states(raw[command[t]]) for t in TAILS}
    except (struct.error, CdrError) as err:
        raise BagError(f"bag {info.path}: a rig message is malformed ({_first_line(err)})") from None
    # Sorted unique stamps of each topic and the index of each one's first message.
    firsts = {t: np.unique(columns[t][0], return_index=True) for t in TAILS}
    accel_unique, accel_first = np.unique(accel_stamps, return_index=True)
    t_ns = np.intersect1d(np.intersect1d(firsts["right"][0], firsts["left"][0], assume_unique=True),
                          accel_unique, assume_unique=True)

    def at(unique: np.ndarray, first: np.ndarray, values: np.ndarray) -> np.ndarray:
        return values[first[np.searchsorted(unique, t_ns)]]

    strain_ue = np.column_stack([at(*firsts[t], columns[t][1]) for t in TAILS]).reshape(-1, 2)
    force = np.column_stack([at(*firsts[t], columns[t][2]) for t in TAILS]).reshape(-1, 2)
    voltage = np.full((len(t_ns), 2), np.nan)
    for i, t in enumerate(TAILS):
        stamps, _, effort = commands[t]
        unique, first = np.unique(stamps, return_index=True)
        if len(unique):
            pos = np.clip(np.searchsorted(unique, t_ns), 0, len(unique) - 1)
            hit = unique[pos] == t_ns
            voltage[hit, i] = effort[first[pos[hit]]]
    segments = {}
    store = typestore()
    session = ((info.metadata or {}).get("rig_description") or {}).get("session_id")
    for data in raw[SEGMENTS_TOPIC]:
        try:
            seg = decode(store.deserialize_cdr(data, "std_msgs/msg/String").data)
        except ConfigError as err:
            raise BagError(f"bag {info.path}: a recorded excitation segment is invalid ({err})") from None
        if session is None or seg.session_id == session:  # (another graph's segments on the domain: not this run's)
            segments.setdefault(seg.index, seg)
    return BagData(t_ns=t_ns, strain_ue=strain_ue, excitation_force_ue_per_s2=force,
                   base_accel_m_s2=at(accel_unique, accel_first, accel), voltage_v=voltage, info=info,
                   segments=tuple(segments[i] for i in sorted(segments)), gaps=sample_gaps(t_ns, _period_ns(info)))


def _period_ns(info: BagInfo) -> int | None:
    """The rig's sample period from the recorded rig description (None for a bag without one)."""
    rate = ((info.metadata or {}).get("rig_description") or {}).get("sample_rate_hz")
    return int(round(1e9 / rate)) if isinstance(rate, (int, float)) and rate > 0 else None


def sample_gaps(t_ns: np.ndarray, period_ns: int | None) -> tuple:
    """Runs of missing sample instants between the first and the last: ((first, last) ns, ...) inclusive."""
    if period_ns is None or len(t_ns) < 2:
        return ()
    steps = np.diff(t_ns)
    where = np.flatnonzero(steps != period_ns)
    return tuple((int(t_ns[i] + period_ns), int(t_ns[i + 1] - period_ns)) for i in where if steps[i] > period_ns)


def json_documents(path: str | pathlib.Path, topic: str, schema: str) -> list[dict]:
    """The JSON documents of schema ``schema`` recorded on the ``std_msgs/String`` topic ``topic``, in bag order.

    :class:`BagError` if one is not such a document (one line naming it).
    """
    store = typestore()
    out = []
    for _, t_ns, data in iter_messages(path, [topic]):
        try:
            out.append(decode_document(store.deserialize_cdr(data, "std_msgs/msg/String").data, schema,
                                       f"{topic} message"))
        except ConfigError as err:
            raise BagError(f"bag {path}: {err}") from None
    return out


@dataclasses.dataclass(frozen=True)
class ParameterChange:
    """A parameter set, changed or declared while recording (from ``/parameter_events``)."""

    t_ns: int
    node: str
    name: str
    value: object
    kind: str  # "new" or "changed"


_VALUE_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value", 5: "byte_array_value",
                 6: "bool_array_value", 7: "integer_array_value", 8: "double_array_value", 9: "string_array_value"}


def parameter_changes(path: str | pathlib.Path) -> list[ParameterChange]:
    """Every parameter declaration and change recorded on ``/parameter_events``, in bag-time order."""
    store = typestore()
    out = []
    for _, t_ns, data in iter_messages(path, ["/parameter_events"]):
        event = store.deserialize_cdr(data, "rcl_interfaces/msg/ParameterEvent")
        for kind, params in (("new", event.new_parameters), ("changed", event.changed_parameters)):
            for p in params:
                field = _VALUE_FIELDS.get(p.value.type)
                value = getattr(p.value, field) if field else None
                if hasattr(value, "tolist"):
                    value = value.tolist()
                out.append(ParameterChange(t_ns, event.node, p.name, value, kind))
    return out


def describe(info: BagInfo) -> str:
    """``ros2 bag info``-like text: files, duration, state, topics with counts, experiment."""
    rec = info.recording or {}
    lines = [
        f"bag:        {info.path}",
        f"files:      {len(info.files)} closed segment(s)"
        + (f", {len(info.partial_files)} unclosed (not read): {', '.join(str(p) for p in info.partial_files)}"
           if info.partial_files else ""),
        f"state:      {rec.get('state', 'unknown (not written by bag_recorder)')}"
        + ("" if info.complete or not rec or info.corrupt_files
           else " -- the recording did not stop cleanly; the closed segments are complete"),
        *(f"CORRUPT:    {file.name}: {why} -- the bag is not complete" for file, why in info.corrupt_files),
        f"duration:   {info.duration_ns * 1e-9:.6f} s from {info.start_ns * 1e-9:.6f} s",
        f"messages:   {info.message_count}"
        + (f" ({rec['dropped']} dropped by the recorder)" if rec.get("dropped") else ""),
        "topics:",
    ]
    width = max((len(t) for t in info.topics), default=0)
    for name, topic in sorted(info.topics.items()):
        lines.append(f"  {name:<{width}}  {topic.msgtype:<36} {topic.message_count:>9}")
    meta = info.metadata
    if meta:
        lines.append(f"experiment: started {meta['wall_clock_start']}, seed {meta['seed']}, "
                     f"nodes {', '.join(meta['nodes'])}")
        if meta.get("experiment"):
            doc = meta["experiment"].get("experiment", meta["experiment"])
            lines.append(f"            {doc.get('name', '')}: {doc.get('description', '')}")
    return "\n".join(lines)
