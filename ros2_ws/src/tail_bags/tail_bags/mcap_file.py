"""One MCAP file of a rosbag2 bag, written as Jazzy's rosbag2 MCAP storage plugin writes it.

ROS-free; the writer (:mod:`.writer`) opens one per segment. Written with the
``mcap`` library's writer (``mcap.writer.Writer``), which, unlike rosbags' MCAP
writer, lets every record say what rosbag2 says:

* header: profile ``ros2``;
* one schema per message type: encoding ``ros2msg``, the ``.msg`` definition
  with its dependencies (rosbags' ``generate_msgdef``, the text rosbag2 embeds);
* one channel per topic: message encoding ``cdr``, metadata
  ``offered_qos_profiles`` (the version-9 YAML list) and ``topic_type_hash``
  (the type's RIHS01 hash, as Jazzy's writer sets it);
* messages with log time = publish time = the bag time given;
* at close, a metadata record named ``rosbag2`` whose ``serialized_metadata``
  is the bag's metadata (the body of metadata.yaml, ``ros_distro`` and
  ``custom_data`` included) as it stands once this file is listed: what a tool
  that reads only this file (or rosbag2's own reindexer) gets;
* chunks of about 1 MiB with CRCs, optionally zstd-compressed
  (``compression="zstd"``: the MCAP chunk compression that rosbag2's MCAP
  storage presets ``zstd_fast`` / ``zstd_small`` select, at zstd's default
  level 3). Compression is inside the storage, so metadata.yaml's
  ``compression_format`` / ``compression_mode`` stay empty, as rosbag2 writes
  them for MCAP chunk compression (they name rosbag2's own file/message
  compression, which is not used).
"""

from __future__ import annotations

import importlib.metadata
import os

import yaml
from mcap.writer import CompressionType, Writer

__all__ = ["COMPRESSIONS", "McapFileWriter", "qos_metadata_text"]

#: Chunk compressions offered: none, or zstd (what rosbag2's MCAP presets use for long recordings).
COMPRESSIONS = ("none", "zstd")
_COMPRESSION_TYPES = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD}
#: Chunk size before a chunk is closed (rosbags' and libmcap's default: 1 MiB).
CHUNK_SIZE = 1 << 20
_SAFE_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _library() -> str:
    try:
        return f"tail_bags {importlib.metadata.version('tail_bags')}; mcap {importlib.metadata.version('mcap')}"
    except importlib.metadata.PackageNotFoundError:
        return "tail_bags"


def qos_metadata_text(profiles: list) -> str:
    """The channel's ``offered_qos_profiles`` text: the version-9 list of QoS mappings as YAML (``[]`` if none)."""
    return yaml.dump(profiles, Dumper=_SAFE_DUMPER, sort_keys=False, default_flow_style=False).strip()


class McapFileWriter:
    """Writes one MCAP file (see the module docstring); ``path`` must not exist."""

    def __init__(self, path: str | os.PathLike, compression: str = "none"):
        if compression not in _COMPRESSION_TYPES:
            raise ValueError(f"compression = {compression!r}; accepted: {', '.join(COMPRESSIONS)}")
        self.path = path
        self._file = open(path, "xb")
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=_COMPRESSION_TYPES[compression])
        self._writer.start(profile="ros2", library=_library())
        self._schemas: dict[str, int] = {}

    def add_channel(self, topic: str, msgtype: str, msgdef: str, type_hash: str, offered_qos: list) -> int:
        """Register a topic's channel (and its type's schema, once); returns the channel id ``write`` takes."""
        schema = self._schemas.get(msgtype)
        if schema is None:
            schema = self._schemas[msgtype] = self._writer.register_schema(msgtype, "ros2msg", msgdef.encode())
        return self._writer.register_channel(topic, "cdr", schema, {
            "offered_qos_profiles": qos_metadata_text(offered_qos),
            "topic_type_hash": type_hash,
        })

    def write(self, channel_id: int, t_ns: int, data: bytes) -> None:
        """Append one serialized message logged (and published) at ``t_ns``."""
        self._writer.add_message(channel_id, t_ns, data, t_ns)

    def close(self, serialized_metadata: str) -> None:
        """Write the ``rosbag2`` metadata record, the summary and footer, and close the file."""
        self._writer.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata})
        self._writer.finish()
        self._file.close()
