"""Lockstep real-time factor of the rig's node graph, against the rclpy ping-pong bound, in one run.

Measures, interleaved and repeated (the machine is shared and noisy; medians are reported):

* ``in_process``: plant, excitation generator and two pass-through controllers in one executor;
* ``processes``: the same four nodes, each its own installed executable;
* ``processes_laws``: the same, with two real controllers instead of the pass-through ones --
  cubic velocity feedback on the right tail, positive position feedback on the left (the
  controllers' default gains), each in its own process;
* ``ping_pong``: the bound -- round trips per second between two processes that
  echo a ``sensor_msgs/JointState`` with the rig's QoS and executor. A lockstep
  step needs at least one such round trip (plant -> controllers -> plant).

Usage (after ``scripts/setup.sh``; ``source scripts/env.sh``)::

    python benchmarks/lockstep_rtf.py [--rig-seconds 5] [--repeats 3] [--json out.json]

Reports steps/s, real-time factor (steps/s over the 2 kHz sample rate) and
the ratio of each to the ping-pong bound.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SAMPLE_RATE_HZ = 2000.0


def _pong() -> None:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from tail_common.ros.node_main import make_executor, spin_until_shutdown
    from tail_common.ros.qos import LOCKSTEP_QOS

    rclpy.init()
    node = Node("bench_pong")
    pub = node.create_publisher(JointState, "/bench/pong", LOCKSTEP_QOS)
    node.create_subscription(JointState, "/bench/ping", pub.publish, LOCKSTEP_QOS)
    ex = make_executor()
    ex.add_node(node)
    try:
        spin_until_shutdown(ex)
    except (KeyboardInterrupt, Exception):
        pass  # shutdown by the benchmark's SIGINT
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def ping_pong(round_trips: int, domain: int) -> float:
    """Round trips per second between this process and a pong process."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from tail_common.ros.node_main import make_executor
    from tail_common.ros.qos import LOCKSTEP_QOS

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    pong = subprocess.Popen([sys.executable, __file__, "--role", "pong"], env=env, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("bench_ping", context=context)
    pub = node.create_publisher(JointState, "/bench/ping", LOCKSTEP_QOS)
    msg = JointState(name=["right_tail"], position=[1.0], effort=[0.0])
    count = [0]
    marks = {}

    def on_pong(m):
        count[0] += 1
        if count[0] == 100:
            marks["start"] = time.perf_counter()
        if count[0] == round_trips + 100:
            marks["end"] = time.perf_counter()
            return
        pub.publish(msg)

    node.create_subscription(JointState, "/bench/pong", on_pong, LOCKSTEP_QOS)
    ex = make_executor(context)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + 30
        while (pub.get_subscription_count() < 1 or node.count_publishers("/bench/pong") < 1) \
                and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.5)
        pub.publish(msg)
        deadline = time.monotonic() + 120
        while "end" not in marks and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        if "end" not in marks:
            raise RuntimeError("ping-pong did not complete")
        return round_trips / (marks["end"] - marks["start"])
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        pong.send_signal(2)
        try:
            pong.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pong.kill()
            pong.wait()


def in_process(rig_seconds: float, domain: int) -> float:
    """Lockstep steps per second with every node in one executor."""
    from tail_bringup.graph import InProcessGraph
    from tail_bringup.graph_spec import GraphSpec

    plant = {"duration_s": rig_seconds}
    generator = {"amplitude_g": 3.0, "frequency_hz": 18.0}
    with InProcessGraph(GraphSpec.from_parameters(plant, generator, {"right": {}, "left": {}}), domain_id=domain) as g:
        if not g.spin_until(lambda: g.plant.done, timeout_s=600):
            raise RuntimeError("in-process run did not finish")
        return g.plant.rig.k / (g.plant._finished_wall - g.plant._started_wall)


#: Controllers of the ``processes_laws`` configuration (parameters of each tail's controller node).
LAWS = {"right": {"law": "cubic_velocity"}, "left": {"law": "ppf"}}


def processes(rig_seconds: float, domain: int, controllers: dict | None = None) -> float:
    """Lockstep steps per second with each node in its own process (read from the plant's diagnostics)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from tail_bringup.graph import ProcessGraph
    from tail_bringup.graph_spec import GraphSpec
    from tail_common.ros.node_main import make_executor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("bench_diagnostics", context=context)
    final = {}

    def on_diag(msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name.startswith("plant_simulator") and values.get("state") == "done":
                final.update(values)

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    ex = make_executor(context)
    ex.add_node(node)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    plant = {"duration_s": rig_seconds, "shutdown_when_done": True}
    generator = {"amplitude_g": 3.0, "frequency_hz": 18.0}
    logs = tempfile.mkdtemp(prefix="lockstep_rtf_")
    try:
        spec = GraphSpec.from_parameters(plant, generator, controllers or {"right": {}, "left": {}})
        with ProcessGraph(spec, env=env, log_dir=logs) as g:
            deadline = time.monotonic() + 600
            while not final and time.monotonic() < deadline and g.processes["plant_simulator"].poll() is None:
                ex.spin_once(timeout_sec=0.05)
            linger = time.monotonic() + 2.0
            while not final and time.monotonic() < linger:
                ex.spin_once(timeout_sec=0.05)
        if final:
            return int(final["sample"]) / float(final["run_wall_s"])
        # The plant's last /diagnostics can be lost as its process exits: its log line has the same numbers.
        with open(os.path.join(logs, "plant_simulator.log")) as f:
            done = re.search(r"run complete: (\d+) samples, [\d.]+ s of rig time in ([\d.]+) s wall", f.read())
        if done is None:
            raise RuntimeError(f"multi-process run did not report completion (logs in {logs})")
        return int(done.group(1)) / float(done.group(2))
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--role", default="bench", choices=("bench", "pong"), help=argparse.SUPPRESS)
    p.add_argument("--rig-seconds", type=float, default=5.0, help="rig time per lockstep run (default 5 s)")
    p.add_argument("--round-trips", type=int, default=20000, help="ping-pong round trips per run")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repetitions (median reported)")
    p.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "61")))
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args()
    if args.role == "pong":
        _pong()
        return
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    runs = {"ping_pong": [], "in_process": [], "processes": [], "processes_laws": []}
    for _ in range(args.repeats):
        runs["ping_pong"].append(ping_pong(args.round_trips, args.domain))
        runs["in_process"].append(in_process(args.rig_seconds, args.domain))
        runs["processes"].append(processes(args.rig_seconds, args.domain))
        runs["processes_laws"].append(processes(args.rig_seconds, args.domain, LAWS))
    med = {k: statistics.median(v) for k, v in runs.items()}
    bound = med["ping_pong"]
    print(f"lockstep at {SAMPLE_RATE_HZ:.0f} Hz, plant + generator + 2 controllers (pass-through unless named), "
          f"{args.repeats} interleaved runs of {args.rig_seconds:g} s rig time (median; all runs in brackets)")
    print(f"  ping-pong bound (2 processes): {bound:8.0f} round trips/s  "
          f"[{', '.join(f'{x:.0f}' for x in runs['ping_pong'])}]")
    for key, label in (("in_process", "all in one process"), ("processes", "each in its own process"),
                       ("processes_laws", "cubic + PPF, own processes")):
        rate = med[key]
        print(f"  {label:26s}: {rate:8.0f} steps/s = {rate / SAMPLE_RATE_HZ:5.2f} x real time = "
              f"{rate / bound:4.2f} x the ping-pong bound  [{', '.join(f'{x:.0f}' for x in runs[key])}]")
    print(f"  real controllers / pass-through controllers (each in its own process): "
          f"{med['processes_laws'] / med['processes']:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": runs, "median": med, "sample_rate_hz": SAMPLE_RATE_HZ}, f, indent=2)


if __name__ == "__main__":
    main()
