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

from tail_bags.metadata import EXPERIMENT_KEY, encode_metadata, experiment_metadata
from tail_bags.reader import bag_info, decode_joint_states, iter_messages
from tail_bags.testing import accel_bytes, clock_bytes, jazzy_metadata_problems, joint_state_bytes, string_bytes
from tail_bags.writer import BAG_METADATA_TOPIC, OPEN_DIR, BagWriter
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


def _recorded(got: dict, segments: int) -> dict:
    """The messages put, from what a reader got: the writer's own metadata message (one per segment) taken out."""
    assert len(got.pop(BAG_METADATA_TOPIC)) == segments
    return got


def test_round_trip_keeps_every_message_its_bytes_header_timestamps_and_order_across_segments(tmp_path):
    stream = _stream(3000)  # 1.5 s of rig time in 0.25 s segments
    # A wall clock that stands still: segments split by bag time only (exactly 6), however slow the disk is
    # (a loaded machine's slow fsyncs once made 7: test_a_slow_disk_... below covers the wall-clock split).
    stats = _write(tmp_path / "bag", stream, segment_duration_s=0.25, clock=lambda: 0.0)
    assert (stats.received, stats.dropped, stats.written) == (len(stream), 0, len(stream))
    assert stats.segments == 6
    expected = _per_topic(stream)

    # rosbags' own directory reader, file by file.
    with Reader(tmp_path / "bag") as reader:
        got = {}
        for conn, t, data in reader.messages():
            got.setdefault(conn.topic, []).append((t, bytes(data)))
        assert reader.message_count == len(stream) + stats.segments
    assert _recorded(got, stats.segments) == expected

    # The time-ordered stream across segments (what the player replays).
    merged = list(iter_messages(tmp_path / "bag"))
    assert [m[1] for m in merged] == sorted(m[1] for m in merged)
    assert _per_topic([(topic, None, data, t) for topic, t, data in merged]) == expected
    assert len(list(iter_messages(tmp_path / "bag", [BAG_METADATA_TOPIC]))) == stats.segments  # (asked by name)


def test_segments_read_with_the_independent_mcap_reader_hold_the_same_messages_and_definitions(tmp_path):
    stream = _stream(1200)
    stats = _write(tmp_path / "bag", stream, segment_duration_s=0.2)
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
    assert _recorded(got, stats.segments) == _per_topic(stream)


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


def test_a_slow_disk_splits_segments_by_wall_time_and_loses_reorders_or_changes_nothing(tmp_path, monkeypatch):
    # Every message takes 1 ms of (explicit) wall time to write: a 0.25 s segment of bag time stays open
    # about 1 s of wall time, so the wall-clock split closes it after 0.25 s -- more, shorter segments --
    # and every message still arrives once, in order, with its bytes (the split bounds a crash's loss).
    from tail_bags.mcap_file import McapFileWriter

    clock = [0.0]
    original = McapFileWriter.write

    def slow_write(self, *args, **kwargs):
        clock[0] += 0.001
        return original(self, *args, **kwargs)

    monkeypatch.setattr(McapFileWriter, "write", slow_write)
    stream = _stream(3000)
    stats = _write(tmp_path / "bag", stream, segment_duration_s=0.25, clock=lambda: clock[0])
    assert (stats.received, stats.dropped, stats.written) == (len(stream), 0, len(stream))
    assert stats.segments > 6 * 3  # split by wall time (about 4 per 0.25 s of bag time), not only by bag time
    info = bag_info(tmp_path / "bag")
    assert info.complete and not info.corrupt_files
    merged = list(iter_messages(info))
    assert _per_topic([(topic, None, data, t) for topic, t, data in merged]) == _per_topic(stream)
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert all(f["duration"]["nanoseconds"] < 250_000_000 for f in meta["files"])


FULL_DISK_WRITER = """
import resource, signal, sys, time
from tail_bags.testing import joint_state_bytes
from tail_bags.writer import BagWriter
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)          # a write beyond the limit fails (EFBIG), as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))  # (per file: one segment)
writer = BagWriter(sys.argv[1], segment_duration_s=0.25, clock=lambda: 0.0)
tid = writer.add_topic("/right_tail/strain", "sensor_msgs/msg/JointState")
def wait_idle():                                        # the writer thread has written all it was handed
    deadline = time.monotonic() + 30
    while writer.error is None and (writer.queue_depth or writer.closing) and time.monotonic() < deadline:
        time.sleep(0.001)
for segment in range(20):                               # 0.25 s of rig time (500 samples) at a time
    frame = "x" * (300 if segment >= 2 else 0)          # from the third segment on, too much for the disk
    accepted = []
    for k in range(500 * segment, 500 * (segment + 1)):
        accepted.append(writer.put(tid, joint_state_bytes("right", k * 500000, float(k), 0.0, frame)))
        if k == 500 * segment:
            wait_idle()  # the first message past a segment's end closes it: the close is over before the next put
    wait_idle()
    if writer.error is not None:
        print(segment, sum(accepted), writer.put(tid, b"x" * 100), writer.stats().segments, flush=True)
        break
try:
    writer.close()
except Exception as err:
    print(type(err).__name__, err)
"""


def test_a_full_disk_is_reported_within_one_segment_and_nothing_more_is_accepted(tmp_path):
    # A file-size limit of 100 kB per file: a 0.25 s segment is about 60 kB, the third one's larger messages
    # make it about 200 kB, so it cannot be written.
    # The failure is known to the writer by the end of the segment whose data did not fit (the recorder
    # reports it at once: test_bag_recorder.py), every later message is refused and counted, the segments
    # closed before it read back complete, and close() says what happened in one line.
    proc = subprocess.run([sys.executable, "-c", FULL_DISK_WRITER, str(tmp_path / "bag")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report, closing = proc.stdout.splitlines()
    segment, accepted, later, closed = report.split()
    closed_ok = int(closed)
    # A segment is closed (written out) when the first message past its end arrives: the failure of segment
    # 2 is known once that message (segment 3's first, accepted before the failure was known) has closed it;
    # from then on nothing is accepted. (The writer script waits for each close: no race with its thread.)
    assert closed_ok == 2 and int(segment) == closed_ok + 1 and int(accepted) == 1 and later == "False"
    assert closing.startswith("BagError") and "writing failed" in closing and "File too large" in closing
    info = bag_info(tmp_path / "bag")
    assert not info.complete and len(info.files) == closed_ok and not info.corrupt_files
    stamps, _, _ = decode_joint_states([data for _, _, data in iter_messages(info)])
    assert stamps.tolist() == [k * 500000 for k in range(500 * closed_ok)]


def test_a_damaged_segment_is_reported_corrupt_and_its_samples_as_a_gap(tmp_path):
    # 5 kB zeroed inside one closed segment: the writer's CRC-32 makes the bag not complete and names the
    # file, read_bag leaves the file out, and the reader's sample index check gives the missing time range.
    from tail_bags.reader import read_bag

    bag = tmp_path / "bag"
    metadata = experiment_metadata(wall_clock_start_ns=0, nodes={}, rig_description={"sample_rate_hz": 2000.0},
                                   packages={}, revision=None)
    writer = BagWriter(bag, segment_duration_s=0.25, clock=lambda: 0.0,
                       custom_data={EXPERIMENT_KEY: encode_metadata(metadata)})
    topics = {"/right_tail/strain": "sensor_msgs/msg/JointState", "/left_tail/strain": "sensor_msgs/msg/JointState",
              "/base/accel": "geometry_msgs/msg/AccelStamped"}
    ids = {t: writer.add_topic(t, m) for t, m in topics.items()}
    for k in range(4000):
        t = k * PERIOD_NS
        writer.put(ids["/right_tail/strain"], joint_state_bytes("right", t, 0.1 * k, 0.0))
        writer.put(ids["/left_tail/strain"], joint_state_bytes("left", t, -0.1 * k, 0.0))
        writer.put(ids["/base/accel"], accel_bytes(t, 1.0))
    writer.close()
    assert bag_info(bag).complete and read_bag(bag).complete and len(read_bag(bag).t_ns) == 4000
    damaged = bag / "bag_3.mcap"
    data = bytearray(damaged.read_bytes())
    data[len(data) // 3: len(data) // 3 + 5000] = bytes(5000)
    damaged.write_bytes(bytes(data))
    info = bag_info(bag)
    assert not info.complete and [(f.name, why.split(" (")[0]) for f, why in info.corrupt_files] == [
        ("bag_3.mcap", "CRC-32 mismatch")]
    record = read_bag(bag)
    assert not record.complete and len(record.gaps) == 1
    first, last = record.gaps[0]
    assert 0.75e9 <= first <= last < 1.0e9  # inside segment 3 (0.75-1.0 s), the missing range named
    missing = (last - first) // PERIOD_NS + 1
    assert missing == 4000 - len(record.t_ns)


SLOW_CLOSING_WRITER = """
import sys, time
from tail_bags.mcap_file import McapFileWriter
from tail_bags.testing import joint_state_bytes
from tail_bags.writer import BagWriter
original, closes = McapFileWriter.close, []
def slow_close(self, serialized_metadata):
    closes.append(1)
    if len(closes) == 4:                                  # the fourth segment's close hangs on a slow disk
        print("closing", flush=True)
        time.sleep(60)
    return original(self, serialized_metadata)
McapFileWriter.close = slow_close
writer = BagWriter(sys.argv[1], segment_duration_s=0.25, clock=lambda: 0.0)
tid = writer.add_topic("/right_tail/strain", "sensor_msgs/msg/JointState")
for k in range(3000):
    writer.put(tid, joint_state_bytes("right", k * 500000, float(k), 0.0))
time.sleep(60)
"""


def test_a_sigkill_during_a_slow_segment_close_loses_that_segment_and_the_queue_only(tmp_path):
    # The writer is killed while the fourth segment's close hangs (a slow disk): the three segments closed
    # before are listed and intact, an unbroken prefix of what was put; the one being closed and whatever
    # was still queued are lost -- what the README's crash section says, whatever the machine's load.
    proc = subprocess.Popen([sys.executable, "-c", SLOW_CLOSING_WRITER, str(tmp_path / "bag")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "closing"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    info = bag_info(tmp_path / "bag")
    assert not info.complete and info.recording["state"] == "recording" and not info.corrupt_files
    assert [f.name for f in info.files] == ["bag_0.mcap", "bag_1.mcap", "bag_2.mcap"]
    stamps, position, _ = decode_joint_states([data for _, _, data in iter_messages(info)])
    assert stamps.tolist() == [k * 500000 for k in range(1500)] and position.tolist() == [float(k) for k in range(1500)]
