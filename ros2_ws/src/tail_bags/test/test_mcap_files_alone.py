"""Each MCAP file stands on its own as Jazzy's rosbag2 writes it; conversion and compression keep the experiment.

Read with the independent readers (the ``mcap`` package and ``mcap-ros2-support``'s decoder) and
compared against rosidl's own type-description files (the ``type_hashes`` the ROS 2 wheels install
under ``share/<package>/msg/<Type>.json``), not against our code.
"""

import datetime
import json
import pathlib
import shutil
import subprocess
import sys
import time

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from tail_bags.metadata import EXPERIMENT_KEY, encode_metadata, experiment_metadata
from tail_bags.reader import bag_info, iter_messages, read_bag
from tail_bags.testing import accel_bytes, clock_bytes, joint_state_bytes, string_bytes
from tail_bags.writer import BAG_METADATA_TOPIC, RECORDING_KEY, WALL_CLOCK_START_KEY, BagWriter

PERIOD_NS = 500_000
TOPICS = {"/right_tail/strain": "sensor_msgs/msg/JointState", "/left_tail/strain": "sensor_msgs/msg/JointState",
          "/base/accel": "geometry_msgs/msg/AccelStamped", "/clock": "rosgraph_msgs/msg/Clock",
          "/operator/notes": "std_msgs/msg/String"}


def _rosidl_hash(msgtype: str) -> str:
    """The RIHS01 hash rosidl's generator wrote for ``msgtype`` into the installed type-description JSON."""
    package, _, name = msgtype.split("/")
    doc = json.loads((pathlib.Path(sys.prefix) / "share" / package / "msg" / f"{name}.json").read_text())
    return next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == msgtype)


def _experiment() -> dict:
    return experiment_metadata(wall_clock_start_ns=1_777_636_800_123_456_000,
                               nodes={"/plant_simulator": {"parameters": {"rig.seed": 3}, "source": "direct"}},
                               rig_description={"sample_rate_hz": 2000.0}, experiment={"name": "sweep"},
                               packages={"tail_bags": "0.2.0"}, revision="abc")


def _write(path, samples=1500, **kwargs) -> tuple[list, BagWriter]:
    """A rig-like run in 0.25 s segments; returns what was put, as (topic, cdr bytes), and the closed writer."""
    writer = BagWriter(path, segment_duration_s=0.25, clock=lambda: 0.0,
                       custom_data={EXPERIMENT_KEY: encode_metadata(_experiment())}, **kwargs)
    ids = {t: writer.add_topic(t, m) for t, m in TOPICS.items()}
    put = [("/operator/notes", string_bytes("segment 0"))]
    for k in range(samples):
        t = k * PERIOD_NS
        put += [("/right_tail/strain", joint_state_bytes("right", t, 0.1 * k, 1.0)),
                ("/left_tail/strain", joint_state_bytes("left", t, -0.1 * k, 2.0)),
                ("/base/accel", accel_bytes(t, 9.8))]
        if k % 10 == 0:
            put.append(("/clock", clock_bytes(t)))
    for topic, data in put:
        assert writer.put(ids[topic], data)
    writer.close()
    return put, writer


def _per_topic(pairs) -> dict:
    out = {}
    for topic, data in pairs:
        out.setdefault(topic, []).append(bytes(data))
    return out


def _read_file(file: pathlib.Path) -> dict:
    """What the independent readers get from one MCAP file alone."""
    with open(file, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        messages, decoded = [], []
        for schema, channel, message, ros_msg in reader.iter_decoded_messages(log_time_order=False):
            messages.append((channel.topic, bytes(message.data)))
            decoded.append((channel.topic, ros_msg))
    return {"header": header, "summary": summary, "records": records, "messages": messages, "decoded": decoded}


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_each_file_alone_gives_jazzy_records_the_rosidl_type_hashes_and_the_experiment(tmp_path, compression):
    wall_before = time.time_ns()
    put, writer = _write(tmp_path / "bag", compression=compression)
    wall_after = time.time_ns()
    files = [tmp_path / "bag" / f"bag_{i}.mcap" for i in range(writer.stats().segments)]
    assert len(files) == 3  # (0.75 s of rig time)
    (tmp_path / "bag" / "metadata.yaml").unlink()  # the files alone from here on

    everything = []
    for index, file in enumerate(files):
        got = _read_file(file)
        assert got["header"].profile == "ros2"
        assert {c.compression for c in got["summary"].chunk_indexes} == {
            "zstd" if compression == "zstd" else ""}
        for channel in got["summary"].channels.values():
            msgtype = got["summary"].schemas[channel.schema_id].name
            assert channel.metadata["topic_type_hash"] == _rosidl_hash(msgtype), channel.topic
            assert channel.metadata["offered_qos_profiles"] == "[]"
        # The rosbag2 record: this file's metadata, Jazzy's distro, the experiment as metadata.yaml had it.
        info = yaml.safe_load(got["records"]["rosbag2"]["serialized_metadata"])
        assert info["ros_distro"] == "jazzy" and info["version"] == 9
        assert info["relative_file_paths"] == [file.name]
        assert info["message_count"] == got["summary"].statistics.message_count == len(got["messages"])
        assert json.loads(info["custom_data"][EXPERIMENT_KEY]) == _experiment()
        recording = json.loads(info["custom_data"][RECORDING_KEY])
        assert recording["state"] == ("closed" if index == len(files) - 1 else "recording")
        assert recording["compression"] == compression
        start = datetime.datetime.fromisoformat(info["custom_data"][WALL_CLOCK_START_KEY].replace("Z", "+00:00"))
        assert wall_before // 1000 <= round(start.timestamp() * 1e6) <= wall_after // 1000
        # The same custom_data is the file's last message, decoded from the embedded schema.
        topic, last = got["decoded"][-1]
        assert topic == BAG_METADATA_TOPIC
        assert json.loads(last.data)["custom_data"] == info["custom_data"]
        for topic, ros_msg in got["decoded"]:
            if topic == "/right_tail/strain":
                assert ros_msg.name == ["right_tail"] and list(ros_msg.effort) == [1.0]
        everything += [m for m in got["messages"] if m[0] != BAG_METADATA_TOPIC]
    # Every message put is in the files, bytes unchanged.
    assert _per_topic(everything) == _per_topic(put)


def test_a_zstd_bag_reads_back_the_same_messages_and_samples_as_an_uncompressed_one(tmp_path):
    put, _ = _write(tmp_path / "plain")
    put_z, _ = _write(tmp_path / "zstd", compression="zstd")
    assert put == put_z
    plain, zstd = list(iter_messages(tmp_path / "plain")), list(iter_messages(tmp_path / "zstd"))
    assert _per_topic((t, d) for t, _, d in zstd) == _per_topic(put)
    assert [(t, s) for t, s, _ in zstd] == [(t, s) for t, s, _ in plain]
    a, b = read_bag(tmp_path / "plain"), read_bag(tmp_path / "zstd")
    assert b.complete and len(b.t_ns) == 1500
    assert (a.t_ns == b.t_ns).all() and (a.strain_ue == b.strain_ue).all()
    sizes = [sum(f.stat().st_size for f in (tmp_path / name).glob("*.mcap")) for name in ("plain", "zstd")]
    assert sizes[1] < sizes[0] / 2  # (the rig's messages differ in a few bytes each: zstd shrinks them a lot)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_rosbags_convert_drops_custom_data_but_the_reader_finds_the_experiment_in_the_messages(tmp_path, storage):
    _write(tmp_path / "bag", compression="zstd")
    convert = shutil.which("rosbags-convert", path=str(pathlib.Path(sys.executable).parent))
    out = tmp_path / "converted"
    proc = subprocess.run([convert, "--src", str(tmp_path / "bag"), "--dst", str(out), "--dst-storage", storage],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    converted = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert converted["custom_data"] is None and converted["ros_distro"] == "rosbags"  # (what rosbags-convert writes)
    info = bag_info(out)
    assert info.metadata == _experiment()
    assert info.recording["state"] == "closed" and info.complete
    assert len(read_bag(out).t_ns) == 1500
