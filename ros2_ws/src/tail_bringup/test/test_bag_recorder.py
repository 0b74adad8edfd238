"""The recorder node on the live graph: every message, bytes identical; metadata; clean stops; SIGKILL."""

import dataclasses
import contextlib
import importlib.metadata
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
import yaml
from mcap.reader import make_reader
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from tail_bags.reader import bag_info, iter_messages, read_bag
from tail_bags.recorder import BagRecorderNode, message_class, node_parameters, rig_topics, spin_until_quiet
from tail_bags.testing import EchoController, RawCapture, jazzy_metadata_problems
from tail_bags.writer import BAG_METADATA_TOPIC, typestore
from tail_bringup.graph import InProcessGraph
from tail_bringup.graph_spec import GraphSpec
from tail_bringup.recorded_run import Recording, record_run, start_recorder_process, wait_for_recorder
from tail_common.parameters import TAILS, load_plant_parameters
from tail_common.ros.node_main import make_executor
from tail_common.topics import SEGMENTS_TOPIC
from tail_excitation.programs import load_program, program_to_mapping
from tail_model.rig import RigConfig
from tail_model.simulation import simulate

SCENARIO = {
    "excitation_program": {
        "output": "shaker",
        "seed": 4,
        "steps": [{"kind": "sine", "amplitude_g": 3.0, "frequency_hz": 18.0, "duration_s": 0.4, "phase_rad": 0.0},
                  {"kind": "frequency_sweep", "amplitude_g": 3.0, "start_hz": 17.9, "stop_hz": 18.1, "step_hz": 0.1,
                   "settle_s": 0.2, "measure_s": 0.1}],
        "events": [{"kind": "pluck", "at_s": 0.05, "tail": "right", "strain_ue": 20.0},
                   {"kind": "hammer", "at_s": 0.3, "tail": "left", "peak_force_ue_per_s2": 5e4}],
    }
}
#: What a rig run publishes (the capture's reference topics); /parameter_events also depends on when
#: each node subscribed, so it is checked on its own.
COMPARED = {t: v for t, v in rig_topics().items() if t != "/parameter_events"}
#: The lockstep topics (published with a deep history).
SAMPLE_TOPICS = ("/right_tail/strain", "/left_tail/strain", "/base/accel", "/right_tail/command", "/left_tail/command")


@pytest.fixture
def program_file(tmp_path):
    path = tmp_path / "program.yaml"
    path.write_text(yaml.safe_dump(SCENARIO))
    return path


def _capture(context):
    return RawCapture(context, {t: (message_class(m), qos) for t, (m, qos) in COMPARED.items()})


def _echo(tail):
    return lambda context: EchoController(tail, context)


def _finish(g, timeout_s=60.0):
    """Spin until the plant is done, then until the last commands have reached every subscriber."""
    assert g.spin_until(lambda: g.plant.done, timeout_s=timeout_s)
    end = time.monotonic() + 0.3
    g.spin_until(lambda: time.monotonic() > end, stop_when_done=False)


def _graph(program_file, ros_domain, duration_s, extra, subscribers):
    plant = {"duration_s": duration_s, "min_strain_subscribers": subscribers, "rig.seed": 0}
    return InProcessGraph(GraphSpec.from_parameters(plant, {"program_file": str(program_file)},
                                                    {t: None for t in TAILS}),
                          extra=(_echo("right"), _echo("left"), *extra), domain_id=ros_domain)


def _bag_per_topic(bag):
    out = {}
    for topic, t, data in iter_messages(bag):
        out.setdefault(topic, []).append((t, data))
    return out


def _stamp_ns(topic, data):
    """Header (or clock) stamp of a captured message, deserialized by rosbags: independent of the recorder."""
    msg = typestore().deserialize_cdr(data, rig_topics()[topic][0])
    stamp = msg.clock if topic == "/clock" else msg.header.stamp
    return stamp.sec * 10**9 + stamp.nanosec


def test_record_then_read_back_holds_every_published_message_bytes_identical_with_metadata(program_file, ros_domain,
                                                                                           tmp_path):
    bag = tmp_path / "bag"
    duration = 1.0
    wall_before = time.time_ns()
    recorder = lambda c: BagRecorderNode(context=c, parameter_overrides=[  # noqa: E731
        Parameter("output", value=str(bag)), Parameter("segment_duration_s", value=0.25)])
    with _graph(program_file, ros_domain, duration, (_capture, recorder), subscribers=3) as g:
        capture, rec = g.extra[2:]
        _finish(g, 120.0)
        spin_until_quiet(g.executor, rec, 0.3, 10.0)
        wanted = {n.get_fully_qualified_name() for n in g.nodes}
        assert g.spin_until(lambda: wanted <= set(rec._nodes), timeout_s=20, stop_when_done=False)
        live_parameters = {n.get_fully_qualified_name(): node_parameters(n) for n in g.nodes if n is not rec}
        graph_hash = {t: str(g.plant.get_publishers_info_by_topic(t)[0].topic_type_hash)
                      for t in ("/right_tail/strain", "/base/accel", "/clock")}
        samples, resends = g.plant.rig.k, g.plant.counters["resends"]
        stats = rec.close()
    wall_after = time.time_ns()

    # Every message the rig published is in the bag, bytes identical, in order, logged at its own stamp.
    recorded = _bag_per_topic(bag)
    for topic in COMPARED:
        assert [d for _, d in recorded.get(topic, [])] == capture.messages[topic], topic
    for topic in ("/right_tail/strain", "/left_tail/strain", "/base/accel", "/right_tail/command", "/clock",
                  "/diagnostics"):
        assert [t for t, _ in recorded[topic]] == [_stamp_ns(topic, d) for d in capture.messages[topic]], topic
    assert len(recorded["/right_tail/strain"]) == samples + resends == 2000 + resends
    assert stats.dropped == 0 and stats.written == sum(len(v) for v in recorded.values())
    assert len(bag_info(bag).files) >= 4  # split every 0.25 s of rig time

    # Read back, the samples are the plant's own: bit-identical to the ROS-free simulation.
    data = read_bag(bag)
    ref = simulate(load_plant_parameters(), RigConfig(seed=0), load_program(program_file), duration)
    assert np.array_equal(data.t_ns, np.arange(2000) * 500_000)
    assert np.array_equal(data.strain_ue, ref.strain_ue)
    assert np.array_equal(data.voltage_v, np.zeros((2000, 2)))
    program_segments = tuple(dataclasses.replace(s, session_id=g.plant.session_id)  # (bound to this rig)
                             for s in load_program(program_file).segments())
    assert len(data.segments) >= 5 and data.segments == program_segments[: len(data.segments)]

    # Metadata: every node's full parameter set, versions, seed, wall-clock start, the program.
    meta = data.metadata
    for name, params in live_parameters.items():
        assert meta["nodes"][name]["parameters"] == params, name
        assert meta["nodes"][name]["source"] == "parameter_services"
    assert meta["nodes"]["/plant_simulator"]["parameters"]["model.right.natural_frequency_hz"] == 9.135
    assert meta["seed"] == {"rig.seed": 0, "excitation_program.seed": 4}
    assert meta["packages"]["rosbags"] == importlib.metadata.version("rosbags")
    assert meta["packages"]["tail_identification"] == importlib.metadata.version("tail_identification")
    assert wall_before <= meta["wall_clock_start_ns"] <= wall_after
    assert meta["excitation_program"] == program_to_mapping(load_program(program_file))

    # Topics carry the offered QoS as Jazzy records it, and the graph's own type hashes.
    topics = data.info.topics
    for name, expected in graph_hash.items():
        assert topics[name].type_hash == expected
    strain_qos = topics["/right_tail/strain"].offered_qos[0]
    assert (strain_qos.reliability.name, strain_qos.durability.name, strain_qos.history.name) == (
        "RELIABLE", "VOLATILE", "UNKNOWN")
    assert topics[SEGMENTS_TOPIC].offered_qos[0].durability.name == "TRANSIENT_LOCAL"
    assert (strain_qos.deadline.sec, strain_qos.deadline.nsec) == (9223372036, 854775807)
    assert jazzy_metadata_problems(bag) == []

    # The independent MCAP reader sees the same messages in the closed segments.
    independent = {}
    for file in data.info.files:
        with open(file, "rb") as handle:
            for schema, channel, message in make_reader(handle).iter_messages():
                assert schema.name == topics[channel.topic].msgtype
                if channel.topic == BAG_METADATA_TOPIC:  # (the writer's own: the bag's custom_data)
                    continue
                assert "reliability: reliable" in channel.metadata["offered_qos_profiles"]
                assert channel.metadata["topic_type_hash"] == graph_hash.get(channel.topic,
                                                                             topics[channel.topic].type_hash)
                independent.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    assert independent == recorded
    # Each file alone (its rosbag2 record, read by the mcap package) gives the experiment's metadata back: as
    # it stood when the file closed (node parameters arrive while recording), complete in the last file.
    for file in data.info.files:
        with open(file, "rb") as handle:
            records = {m.name: m.metadata for m in make_reader(handle).iter_metadata()}
        embedded = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
        assert embedded["ros_distro"] == "jazzy"
        experiment = json.loads(embedded["custom_data"]["tail_testbed.experiment"])
        assert experiment["wall_clock_start_ns"] == meta["wall_clock_start_ns"]
    assert experiment == meta


def test_a_zstd_recording_through_the_recording_api_compresses_every_chunk_and_reads_back_the_plants_samples(
        program_file, ros_domain, tmp_path):
    duration = 0.5
    spec = GraphSpec.from_parameters({"wait_for_controllers": "none"}, {"program_file": str(program_file)},
                                     {t: None for t in TAILS})
    recording = Recording(tmp_path / "bag", duration, recorder={"compression": "zstd", "segment_duration_s": 0.25})
    run = record_run(spec, recording, domain_id=ros_domain)
    assert run.fault is None and run.stats.dropped == 0
    data = read_bag(tmp_path / "bag")
    ref = simulate(load_plant_parameters(), RigConfig(seed=0), load_program(program_file), duration)
    assert np.array_equal(data.t_ns, np.arange(1000) * 500_000) and np.array_equal(data.strain_ue, ref.strain_ue)
    assert data.info.recording["compression"] == "zstd"
    assert data.metadata["nodes"]["/bag_recorder"]["parameters"]["compression"] == "zstd"
    recorded = _bag_per_topic(tmp_path / "bag")
    independent = {}
    for file in data.info.files:  # the independent reader: zstd chunks, the same messages
        with open(file, "rb") as handle:
            reader = make_reader(handle)
            assert {c.compression for c in reader.get_summary().chunk_indexes} == {"zstd"}
            for _, channel, message in reader.iter_messages(log_time_order=False):
                if channel.topic != BAG_METADATA_TOPIC:
                    independent.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    assert {t: sorted(v) for t, v in independent.items()} == {t: sorted(v) for t, v in recorded.items()}


class _Recorder:
    """A recorder in its own process, up and subscribed before the rig exists (as record_run starts it).

    With a probe node of its own to call its stop service.
    """

    def __init__(self, ros_domain, ros_env, bag, name, params):
        self.log = open(bag.parent / f"{name}.log", "wb")
        self.proc = start_recorder_process({"output": str(bag), **params}, ros_env, self.log, name)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=ros_domain)
        self.probe = Node(f"probe_{name}", context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.probe)
        self.stop_client = self.probe.create_client(Trigger, f"/{name}/stop")
        self.status_client = self.probe.create_client(Trigger, f"/{name}/status")
        wait_for_recorder(self.probe, self.executor, self.proc, 60.0)
        self._spin_until(lambda: self.stop_client.service_is_ready() and self.status_client.service_is_ready())

    def _spin_until(self, condition, timeout_s=60.0):
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline and self.proc.poll() is None, "recorder did not answer"
            self.executor.spin_once(timeout_sec=0.05)

    def _call(self, client):
        future = client.call_async(Trigger.Request())
        self._spin_until(future.done)
        return future.result()

    def call_stop(self):
        return self._call(self.stop_client)

    def status(self) -> dict:
        return json.loads(self._call(self.status_client).message)

    def close(self):
        _kill(self.proc)
        self.executor.shutdown()
        self.probe.destroy_node()
        rclpy.shutdown(context=self.context)
        self.log.close()


@contextlib.contextmanager
def _recorder_process(ros_domain, ros_env, bag, name="recorder", **params):
    recorder = _Recorder(ros_domain, ros_env, bag, name, params)
    try:
        yield recorder
    finally:
        recorder.close()


def _prefix_of_capture(bag, capture):
    """Assert the bag holds, per sample topic, an unbroken prefix of what was published; the last strain stamp.

    (``/clock`` and ``/diagnostics`` are published with a history of 10: a recorder in another process
    that falls behind may miss some of them, which the sample topics' deep history prevents.)
    """
    recorded = _bag_per_topic(bag)
    for topic in SAMPLE_TOPICS:
        got = [d for _, d in recorded[topic]]
        assert got == capture.messages[topic][: len(got)], topic
    return recorded["/right_tail/strain"][-1][0]


def _kill(proc):
    if proc.poll() is None:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("how", ["sigint", "sigterm", "service"])
def test_a_clean_stop_loses_nothing_published_before_it(how, program_file, ros_domain, ros_env, tmp_path):
    bag = tmp_path / "bag"
    # A topic silent for 2 s is complete (the plant may pause; a starved recorder may stall a while).
    with _recorder_process(ros_domain, ros_env, bag, drain_quiet_s=2.0) as recorder:
        with _graph(program_file, ros_domain, 0.8, (_capture,), subscribers=3) as g:
            capture = g.extra[2]
            assert g.spin_until(lambda: g.plant.rig.t_s >= 0.4, timeout_s=60)
            stopped_at_ns = g.plant.rig.t_ns
            if how == "service":
                answer = recorder.call_stop()  # the rig is paused meanwhile (nobody spins it)
                assert answer.success and str(bag) in answer.message
            else:
                recorder.proc.send_signal(signal.SIGINT if how == "sigint" else signal.SIGTERM)
            _finish(g)
            assert recorder.proc.wait(timeout=30) == 0
    info = bag_info(bag)
    assert info.complete and not info.partial_files
    assert _prefix_of_capture(bag, capture) >= stopped_at_ns
    assert jazzy_metadata_problems(bag) == []


def test_sigkill_halfway_leaves_complete_closed_segments_and_loses_at_most_the_open_one(program_file, ros_domain,
                                                                                        ros_env, tmp_path):
    """What a SIGKILL of the recorder loses is the bag's open segment only -- here, nothing.

    The rig is held still before the kill until the recorder says it has taken everything published, the
    wall-clock split has closed its open segment (the rig stands still) and no segment is being closed: a
    state the kill cannot race with (a segment close under way, which a slow disk makes long, would also be
    lost: test_bag_writer.py's slow-close and killed-writer tests count those losses exactly).
    """
    bag = tmp_path / "bag"
    segment_s = 0.25
    with _recorder_process(ros_domain, ros_env, bag, segment_duration_s=segment_s) as recorder:
        with _graph(program_file, ros_domain, 1.4, (_capture,), subscribers=3) as g:
            capture = g.extra[2]
            assert g.spin_until(lambda: g.plant.rig.t_s >= 0.9, timeout_s=60)
            killed_at_ns = g.plant.rig.t_ns
            published = {t: len(capture.messages[t]) for t in SAMPLE_TOPICS}
            deadline = time.monotonic() + 60
            while True:
                status = recorder.status()
                # (The in-process capture may still have the last command to take: at least as many.)
                if (all(status["topics"].get(t, 0) >= n for t, n in published.items())
                        and status["queue_depth"] == 0 and not status["closing_segment"]
                        and status["open_segment_messages"] == 0):
                    break
                assert time.monotonic() < deadline, status
            recorder.proc.send_signal(signal.SIGKILL)
            recorder.proc.wait(timeout=10)
            _finish(g)  # the rig does not care
            assert g.plant.rig.k == 2800
    info = bag_info(bag)
    assert not info.complete and info.recording["state"] == "recording" and not info.corrupt_files
    assert len(info.files) >= 3 and len(info.partial_files) <= 1
    last_ns = _prefix_of_capture(bag, capture)  # the closed segments read back complete
    recorded = _bag_per_topic(bag)
    lost = sum(n - len(recorded.get(t, [])) for t, n in published.items())  # of what was out at the kill
    assert lost <= 0 and last_ns >= killed_at_ns - 500_000  # everything published (2 kHz) was in closed segments
    assert jazzy_metadata_problems(bag) == []


def test_an_existing_output_path_or_bad_parameter_is_refused_with_one_line_and_nothing_overwritten(ros_env, tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "keep.txt").write_text("precious")
    for params, needle in (({"output": str(tmp_path / "bag")}, "exists already"),
                           ({"output": str(tmp_path / "other"), "segment_duration_s": -1.0}, "segment_duration_s")):
        proc = start_recorder_process(params, ros_env, subprocess.PIPE)
        out, _ = proc.communicate(timeout=60)
        errors = [line for line in out.decode().splitlines() if "error" in line]
        assert proc.returncode == 2, out
        assert len(errors) == 1 and needle in errors[0]
    assert os.listdir(tmp_path / "bag") == ["keep.txt"] and not (tmp_path / "other").exists()


FULL_DISK_RUN = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)          # a write beyond the limit fails (EFBIG), as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
from tail_bringup.graph_spec import GraphSpec
from tail_bringup.recorded_run import Recording, record_run
from tail_common.errors import BagError
spec = GraphSpec.from_parameters({}, {"amplitude_g": 1.0, "frequency_hz": 18.0}, {"right": {}, "left": {}})
try:
    record_run(spec, Recording(sys.argv[1], 20.0, recorder={"segment_duration_s": 0.5}), domain_id=int(sys.argv[2]))
except BagError as err:
    print(err)
"""


def test_a_write_failure_stops_the_recorded_run_at_once_with_one_line(tmp_path, ros_domain, ros_env):
    # The bag's segment files may not exceed 200 kB (a 0.5 s segment of the rig is about 300 kB): the first
    # segment cannot be written. The run of 20 s stops at once with one line naming the bag, the rig time
    # and the cause -- not 20 s later at the stop (the first probe: ENOSPC after 1.5 s, silence for 85 s).
    proc = subprocess.run([sys.executable, "-c", FULL_DISK_RUN, str(tmp_path / "bag"), str(ros_domain)],
                          capture_output=True, text=True, timeout=300, env=ros_env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (line,) = [line for line in proc.stdout.splitlines() if line.startswith("the recorder")]
    assert line.startswith(f"the recorder cannot write {tmp_path / 'bag'} (rig time ") and "File too large" in line
    rig_time_s = float(line.split("(rig time ")[1].split(" s)")[0])
    assert rig_time_s < 10.0  # stopped long before the run's 20 s
