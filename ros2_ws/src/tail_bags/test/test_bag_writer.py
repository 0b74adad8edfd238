"""The crash-safe bag writer, without ROS: round trip, Jazzy metadata, independent MCAP reading, drops, crashes."""

import json
import os
import signal
import subprocess
import sys
import threading

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from tail_bags.reader import bag_info, decode_joint_states, iter_messages
from tail_bags.testing import clock_bytes, jazzy_metadata_problems, joint_state_bytes, string_bytes
from tail_bags.writer import OPEN_DIR, BagWriter
from tail_common.errors import BagError

PERIOD_NS = 500_000  # 2 kHz


def _stream(n: int):
    """(topic, msgtype, bytes, expected log time) of a small rig-like run: two strain topics, a clock, strings.

    The expected log times are computed here from the stamps the messages were built with (header
    stamp; a string gets the latest stamp before it, and strings before any stamp get the first one).
    """
    out = [("/excitation/segments", "std_msgs/msg/String", string_bytes("first segment"), 0)]
    for k in range(n):
        t = 1_000_000_000 + k * PERIOD_NS  # the run starts at 1 s of rig time
        if k == 0:
            out[0] = out[0][:3] + (t,)
        out.append(("/right_tail/strain", "sensor_msgs/msg/JointState", joint_state_bytes("right", t, 0.1 * k, 1.0), t))
        out.append(("/left_tail/strain", "sensor_msgs/msg/JointState", joint_state_bytes("left", t, -0.1 * k, 2.0), t))
        if k % 10 == 0:
            out.append(("/clock", "rosgraph_msgs/msg/Clock", clock_bytes(t), t))
        if k % 700 == 350:
            out.append(("/excitation/progress", "std_msgs/msg/String", string_bytes(f"step {k}"), t))
    return out


def _write(path, stream, **kwargs):
    writer = BagWriter(path, **kwargs)
    ids = {}
    for topic, msgtype, _, _ in stream:
        if topic not in ids:
            ids[topic] = writer.add_topic(topic, msgtype)
    for topic, _, data, _ in stream:
        assert writer.put(ids[topic], data)
    return writer.close()


def _per_topic(stream):
    out = {}
    for topic, _, data, t in stream:
        out.setdefault(topic, []).append((t, data))
    return out


def test_round_trip_keeps_every_message_its_bytes_header_timestamps_and_order_across_segments(tmp_path):
    stream = _stream(3000)  # 1.5 s of rig time in 0.25 s segments
    stats = _write(tmp_path / "bag", stream, segment_duration_s=0.25)
    assert (stats.received, stats.dropped, stats.written) == (len(stream), 0, len(stream))
    assert stats.segments == 6
    expected = _per_topic(stream)

    # rosbags' own directory reader, file by file.
    with Reader(tmp_path / "bag") as reader:
        got = {}
        for conn, t, data in reader.messages():
            got.setdefault(conn.topic, []).append((t, bytes(data)))
        assert reader.message_count == len(stream)
    assert got == expected

    # The time-ordered stream across segments (what the player replays).
    merged = list(iter_messages(tmp_path / "bag"))
    assert [m[1] for m in merged] == sorted(m[1] for m in merged)
    assert _per_topic([(topic, None, data, t) for topic, t, data in merged]) == expected


def test_segments_read_with_the_independent_mcap_reader_hold_the_same_messages_and_definitions(tmp_path):
    stream = _stream(1200)
    _write(tmp_path / "bag", stream, segment_duration_s=0.2)
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    types = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in info["topics_with_message_count"]}
    got = {}
    for name in info["relative_file_paths"]:
        with open(tmp_path / "bag" / name, "rb") as handle:
            reader = make_reader(handle)
            assert reader.get_header().profile == "ros2"
            for schema, channel, message in reader.iter_messages():
                assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
                assert schema.name == types[channel.topic]
                assert channel.metadata["offered_qos_profiles"] == "[]"  # no publishers: nothing offered
                assert message.log_time == message.publish_time
                got.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
            summary = reader.get_summary()
            assert summary.statistics.message_count == sum(
                f["message_count"] for f in info["files"] if f["path"] == name)
    assert got == _per_topic(stream)


def test_metadata_yaml_is_what_jazzy_reads_and_the_checker_can_tell(tmp_path):
    _write(tmp_path / "bag", _stream(500), segment_duration_s=0.1, custom_data={"note": "x"})
    assert jazzy_metadata_problems(tmp_path / "bag") == []
    doc = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == [f"bag_{i}.mcap" for i in range(len(info["files"]))]
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    assert info["duration"]["nanoseconds"] == 499 * PERIOD_NS
    assert json.loads(info["custom_data"]["tail_testbed.recording"])["state"] == "closed"
    # The checker is not a rubber stamp: the pre-Jazzy (version 8) string form of the QoS is refused.
    info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"] = "- history: 3\n  depth: 0"
    (tmp_path / "bag" / "metadata.yaml").write_text(yaml.safe_dump(doc))
    assert any("offered_qos_profiles" in p for p in jazzy_metadata_problems(tmp_path / "bag"))


def test_receive_timestamps_are_made_strictly_increasing_so_equal_times_keep_their_order(tmp_path):
    writer = BagWriter(tmp_path / "bag", timestamps="receive")
    tid = writer.add_topic("/chatter", "std_msgs/msg/String")
    payloads = [string_bytes(str(i)) for i in range(5)]
    for data, t in zip(payloads, (100, 100, 100, 90, 200)):
        writer.put(tid, data, t)
    writer.close()
    assert [(t, d) for _, t, d in iter_messages(tmp_path / "bag")] == list(zip((100, 101, 102, 103, 200), payloads))


def test_a_full_queue_drops_and_counts_instead_of_blocking_and_loses_nothing_it_accepted(tmp_path):
    writer = BagWriter(tmp_path / "bag", queue_capacity=5)
    tid = writer.add_topic("/right_tail/strain", "sensor_msgs/msg/JointState")
    release = threading.Event()
    real_write = writer._write

    def stalled_write(*item):  # a disk that stops responding
        release.wait()
        real_write(*item)

    writer._write = stalled_write
    results = [writer.put(tid, joint_state_bytes("right", k * PERIOD_NS, 0.0, 0.0)) for k in range(50)]
    assert writer.received <= 6 and writer.dropped == 50 - writer.received
    assert results.count(True) == writer.received
    release.set()
    stats = writer.close()
    assert stats.written == stats.received and stats.dropped == 50 - stats.received
    assert bag_info(tmp_path / "bag").recording["dropped"] == stats.dropped


def test_an_existing_bag_path_is_refused_and_left_untouched(tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "keep.txt").write_text("precious")
    with pytest.raises(BagError) as err:
        BagWriter(tmp_path / "bag")
    assert "exists already" in str(err.value) and str(tmp_path / "bag") in str(err.value)
    assert "\n" not in str(err.value)
    assert sorted(os.listdir(tmp_path / "bag")) == ["keep.txt"]
    assert (tmp_path / "bag" / "keep.txt").read_text() == "precious"


CRASHING_WRITER = """
import os, sys, time
from tail_bags.testing import joint_state_bytes
from tail_bags.writer import BagWriter
writer = BagWriter(sys.argv[1], segment_duration_s=0.25)
tid = writer.add_topic("/right_tail/strain", "sensor_msgs/msg/JointState")
for k in range(100000):
    writer.put(tid, joint_state_bytes("right", k * 500000, float(k), 0.0))
    if k % 100 == 99:
        time.sleep(0.025)   # 0.05 s of rig time every 25 ms of wall time
    if k == 3000:
        print(k, flush=True)
        os.kill(os.getpid(), 9)
"""


def test_a_killed_writer_leaves_complete_closed_segments_and_loses_at_most_the_open_one(tmp_path):
    proc = subprocess.run([sys.executable, "-c", CRASHING_WRITER, str(tmp_path / "bag")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    info = bag_info(tmp_path / "bag")
    assert not info.complete and info.recording["state"] == "recording"
    assert len(info.files) >= 4
    assert info.partial_files and all(OPEN_DIR in str(p) for p in info.partial_files)
    messages = list(iter_messages(info))
    stamps, position, _ = decode_joint_states([data for _, _, data in messages])
    # Closed segments are complete: an unbroken prefix of what was put, stamps and values as written.
    assert [t for _, t, _ in messages] == stamps.tolist() == [k * 500000 for k in range(len(messages))]
    assert position.tolist() == [float(k) for k in range(len(messages))]
    # At most the open segment is lost: 0.25 s of bag time is 500 samples (plus the few still queued).
    assert 3001 - len(messages) <= 500 + 20
