"""Bag recorder throughput while the lockstep loop runs, and offline read speed, against rosbags' own raw loops.

Measured interleaved and repeated in one run (the machine is shared and noisy; medians are reported):

* ``loop``: the lockstep loop at 2 kHz sample rate (plant, excitation generator, two pass-through
  controllers, one executor) without a recorder -- the loop's own speed;
* ``recorder_in_process``: the same loop with the recorder in its executor (the experiment
  runner's default): loop steps/s, messages recorded per wall second, drops;
* ``recorder_process``: the recorder in its own process, recording the in-process loop:
  messages/s it sustained (bag messages over the loop's wall time) and drops;
* ``rosbags_writer``: rosbags' own raw writer loop writing the recorded messages (serialized
  bytes, one MCAP file) as fast as it can; ``bag_writer``: our writer (queue, thread, segments)
  on the same messages, alone; ``bag_writer_zstd``: the same with zstd chunk compression
  (``compression="zstd"``), its rate and bytes on disk as ratios against ``bag_writer`` in the
  same run, and ``read_bag`` of the compressed bag against the uncompressed one;
* ``rosbags_reader``: rosbags' raw reader loop (iterate, deserialize every message, align the
  rig's channels by stamp in dictionaries) on the recorded bag, in rig samples/s; ``read_bag``:
  the offline reader on the same bag.

"Without a drop" is checked, not assumed: the writer's drop counter must be 0 and the bag must
hold every sample instant 0..N-1 of both tails, the accelerometer and both commands.

Usage (after ``scripts/setup.sh``; ``source scripts/env.sh``)::

    python benchmarks/bag_throughput.py [--rig-seconds 5] [--repeats 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import tempfile
import time

SAMPLE_RATE_HZ = 2000.0
PERIOD_NS = 500_000


def _graph(rig_seconds: float, domain: int, extra=(), subscribers: int = 1):
    from tail_bringup.graph import InProcessGraph
    from tail_bringup.graph_spec import GraphSpec

    plant = {"duration_s": rig_seconds, "min_strain_subscribers": subscribers}
    generator = {"amplitude_g": 3.0, "frequency_hz": 18.0, "pluck_tail": "right"}
    return InProcessGraph(GraphSpec.from_parameters(plant, generator, {"right": {}, "left": {}}), extra=extra,
                          domain_id=domain)


def _loop_rate(g) -> float:
    if not g.spin_until(lambda: g.plant.done, timeout_s=900):
        raise RuntimeError("the lockstep run did not finish")
    return g.plant.rig.k / (g.plant._finished_wall - g.plant._started_wall)


def _complete(bag, samples: int) -> bool:
    """True if the bag holds every sample instant of every rig channel (no drop anywhere)."""
    import numpy as np

    from tail_bags.reader import read_bag

    data = read_bag(bag)
    return (data.info.recording["dropped"] == 0 and len(data.t_ns) == samples
            and bool(np.array_equal(data.t_ns, np.arange(samples) * PERIOD_NS))
            and not np.isnan(data.voltage_v).any())


def loop(rig_seconds: float, domain: int) -> dict:
    with _graph(rig_seconds, domain) as g:
        return {"steps_per_s": _loop_rate(g)}


def recorder_in_process(rig_seconds: float, domain: int, bag: str) -> dict:
    from rclpy.parameter import Parameter

    from tail_bags.recorder import BagRecorderNode, spin_until_quiet

    recorder = lambda c: BagRecorderNode(context=c, parameter_overrides=[Parameter("output", value=bag)])  # noqa
    with _graph(rig_seconds, domain, (recorder,), subscribers=2) as g:
        rate = _loop_rate(g)
        wall = g.plant._finished_wall - g.plant._started_wall
        spin_until_quiet(g.executor, g.extra[0], 0.3, 30.0)
        stats = g.extra[0].close()
        samples = g.plant.rig.k
    return {"steps_per_s": rate, "messages_per_s": stats.written / wall, "messages": stats.written,
            "dropped": stats.dropped, "complete": _complete(bag, samples)}


def recorder_process(rig_seconds: float, domain: int, bag: str) -> dict:
    import rclpy
    from rclpy.node import Node

    from tail_bags.reader import bag_info
    from tail_bringup.recorded_run import start_recorder_process, wait_for_recorder
    from tail_common.ros.node_main import make_executor

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    proc = start_recorder_process({"output": bag}, env)
    try:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        probe = Node("bench_probe", context=context)
        executor = make_executor(context)
        executor.add_node(probe)
        try:
            wait_for_recorder(probe, executor, proc, 60.0)
        finally:
            executor.shutdown()
            probe.destroy_node()
            rclpy.shutdown(context=context)
        with _graph(rig_seconds, domain, subscribers=2) as g:
            rate = _loop_rate(g)
            wall = g.plant._finished_wall - g.plant._started_wall
            samples = g.plant.rig.k
            proc.send_signal(signal.SIGINT)  # clean stop: takes everything published before it
            if proc.wait(timeout=120) != 0:
                raise RuntimeError("the recorder did not stop cleanly")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    messages = bag_info(bag).message_count
    return {"steps_per_s": rate, "messages_per_s": messages / wall, "messages": messages,
            "complete": _complete(bag, samples)}


def writers(bag: str, scratch: str) -> dict:
    """rosbags' raw writer loop and our writer on the recorded messages, messages/s."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tail_bags.reader import bag_info, iter_messages, read_bag
    from tail_bags.writer import BagWriter, typestore

    info = bag_info(bag)
    messages = list(iter_messages(info))  # (not the writer's own metadata messages)
    topics = sorted({topic for topic, _, _ in messages})
    raw_path, ours_path = os.path.join(scratch, "raw"), os.path.join(scratch, "ours")
    t0 = time.perf_counter()
    with Writer(raw_path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {t: writer.add_connection(t, info.topics[t].msgtype, typestore=typestore()) for t in topics}
        for topic, t_ns, data in messages:
            writer.write(conns[topic], t_ns, data)
    raw = len(messages) / (time.perf_counter() - t0)
    out = {"rosbags_writer": raw}
    for compression in ("none", "zstd"):
        path = f"{ours_path}_{compression}"
        t0 = time.perf_counter()
        ours = BagWriter(path, compression=compression)
        ids = {t: ours.add_topic(t, info.topics[t].msgtype) for t in topics}
        for topic, _, data in messages:
            ours.put(ids[topic], data)
        ours.close()
        key = "bag_writer" if compression == "none" else f"bag_writer_{compression}"
        out[key] = len(messages) / (time.perf_counter() - t0)
        out[f"{key}_bytes"] = sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path)
                                  if f.endswith(".mcap"))
        t0 = time.perf_counter()
        samples = len(read_bag(path).t_ns)
        out[f"{key}_read_samples_per_s"] = samples / (time.perf_counter() - t0)
        shutil.rmtree(path)
    shutil.rmtree(raw_path)
    return out


def readers(bag: str) -> dict:
    """rosbags' raw reader loop and read_bag, in rig samples (aligned instants) per second."""
    from rosbags.rosbag2 import Reader

    from tail_bags.reader import read_bag
    from tail_bags.writer import typestore

    store = typestore()
    t0 = time.perf_counter()
    channels = {}
    with Reader(bag) as reader:
        wanted = [c for c in reader.connections if c.topic in (
            "/right_tail/strain", "/left_tail/strain", "/base/accel", "/right_tail/command", "/left_tail/command")]
        for conn, _, data in reader.messages(wanted):
            msg = store.deserialize_cdr(data, conn.msgtype)
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            value = msg.accel.linear.z if conn.topic == "/base/accel" else (
                msg.effort[0] if conn.topic.endswith("command") else (msg.position[0], msg.effort[0]))
            channels.setdefault(conn.topic, {}).setdefault(stamp, value)
    stamps = sorted(set(channels["/right_tail/strain"]) & set(channels["/left_tail/strain"])
                    & set(channels["/base/accel"]))
    rows = [(s, channels["/right_tail/strain"][s], channels["/left_tail/strain"][s], channels["/base/accel"][s],
             channels["/right_tail/command"].get(s), channels["/left_tail/command"].get(s)) for s in stamps]
    raw = len(rows) / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    data = read_bag(bag)
    ours = len(data.t_ns) / (time.perf_counter() - t0)
    assert len(data.t_ns) == len(rows) and data.strain_ue[-1, 0] == rows[-1][1][0]
    return {"rosbags_reader": raw, "read_bag": ours}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rig-seconds", type=float, default=5.0, help="rig time per lockstep run (default 5 s)")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repetitions (median reported)")
    p.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "62")))
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    runs: dict[str, list] = {k: [] for k in ("loop", "recorder_in_process", "recorder_process", "io")}
    scratch = tempfile.mkdtemp(prefix="bag_throughput_")
    try:
        for i in range(args.repeats):
            runs["loop"].append(loop(args.rig_seconds, args.domain))
            bag = os.path.join(scratch, f"in_process_{i}")
            runs["recorder_in_process"].append(recorder_in_process(args.rig_seconds, args.domain, bag))
            runs["io"].append({**writers(bag, scratch), **readers(bag)})
            runs["recorder_process"].append(recorder_process(args.rig_seconds, args.domain,
                                                             os.path.join(scratch, f"process_{i}")))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)

    def med(name, key):
        return statistics.median(r[key] for r in runs[name])

    def all_runs(name, key, fmt="{:.0f}"):
        return "[" + ", ".join(fmt.format(r[key]) for r in runs[name]) + "]"

    loop_rate = med("loop", "steps_per_s")
    raw_writer, raw_reader = med("io", "rosbags_writer"), med("io", "rosbags_reader")
    print(f"lockstep at {SAMPLE_RATE_HZ:.0f} Hz sample rate, plant + generator + 2 pass-through controllers, "
          f"{args.repeats} interleaved runs of {args.rig_seconds:g} s rig time (median; all runs in brackets)")
    print(f"  loop alone:                  {loop_rate:8.0f} steps/s {all_runs('loop', 'steps_per_s')}")
    for name, label in (("recorder_in_process", "recorder in the executor"),
                        ("recorder_process", "recorder in its own process")):
        complete = all(r["complete"] for r in runs[name])
        print(f"  {label + ':':<29}{med(name, 'steps_per_s'):8.0f} steps/s "
              f"(x{med(name, 'steps_per_s') / loop_rate:.2f} of the loop alone), "
              f"{med(name, 'messages_per_s'):8.0f} messages/s recorded {all_runs(name, 'messages_per_s')}, "
              f"x{med(name, 'messages_per_s') / raw_writer:.2f} of rosbags' raw writer; "
              f"{'no drop in any run' if complete else 'DROPS: some run is incomplete'}")
    print(f"  rosbags raw writer loop:     {raw_writer:8.0f} messages/s {all_runs('io', 'rosbags_writer')}")
    print(f"  bag_writer (queue, thread, segments): {med('io', 'bag_writer'):8.0f} messages/s "
          f"(x{med('io', 'bag_writer') / raw_writer:.2f}) {all_runs('io', 'bag_writer')}")
    zstd, plain = med("io", "bag_writer_zstd"), med("io", "bag_writer")
    zstd_mb, plain_mb = med("io", "bag_writer_zstd_bytes") / 1e6, med("io", "bag_writer_bytes") / 1e6
    read_ratio = med("io", "bag_writer_zstd_read_samples_per_s") / med("io", "bag_writer_read_samples_per_s")
    print(f"  bag_writer, zstd chunks:     {zstd:8.0f} messages/s (x{zstd / plain:.2f} of uncompressed) "
          f"{all_runs('io', 'bag_writer_zstd')}; files x{zstd_mb / plain_mb:.3f} of uncompressed "
          f"({zstd_mb:.2f} MB vs {plain_mb:.2f} MB); read_bag x{read_ratio:.2f} of uncompressed")
    print(f"  rosbags raw reader loop:     {raw_reader:8.0f} samples/s {all_runs('io', 'rosbags_reader')}")
    print(f"  read_bag:                    {med('io', 'read_bag'):8.0f} samples/s "
          f"(x{med('io', 'read_bag') / raw_reader:.1f}) {all_runs('io', 'read_bag')}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(runs, f, indent=2)


if __name__ == "__main__":
    main()
