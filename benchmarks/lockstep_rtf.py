"""Lockstep and real-time performance of the rig's node graph, against the rclpy round-trip bound, in one run.

Every configuration runs once per repetition, interleaved (the machine is shared and noisy; medians
and every run are reported, and ratios are taken within the run):

* ``ping_pong`` rows -- the bound: round trips per second between two processes that echo a
  ``sensor_msgs/JointState`` with the rig's QoS and executor. A lockstep step needs at least one
  (plant -> controllers -> plant). Measured as the rig now handles its samples (serialized bytes,
  :mod:`tail_common.cdr`) with the middleware's default settings and with the rig's
  (:mod:`tail_common.ros.transport`), and as before (message objects, default settings);
* ``in_process``: plant, excitation generator and two pass-through controllers (``law: zero``) in
  one executor, 2 kHz, spun until the run ends with the end checked on a timer among the events
  (``InProcessGraph.spin_until(check_period_s=...)``, as the main job's recorded runs do);
  ``in_process_per_event``: the same with the end checked after every event (the default spin);
* ``processes``: the same four nodes, each its own installed executable, with the rig's transport
  settings; ``processes_default``: the same with the middleware's defaults (``TAIL_TRANSPORT=default``);
* ``processes_laws``: each in its own process, cubic velocity feedback on the right tail and PPF on
  the left (default gains);
* ``open_loop_<rate>``: no controller in the loop (the open-loop identification experiments), each
  node in its own process with a bag recorder in its own process pacing the plant
  (``/rig/sample_ack``); every sample must be in the bag (read back) and none dropped, at the
  identification plan's 500 Hz (2 RK4 substeps) and at 2 kHz;
* ``realtime_<rate>`` (``--realtime-seconds`` > 0): ``mode:=realtime`` at 1 kHz and 2 kHz, each node in
  its own process, cubic + PPF controllers; the plant's per-sample accounting (commands late, latency
  percentiles and histogram, longest stall) from its final ``/diagnostics``.

``--transport-study`` instead runs only ping-pong variants (what each middleware setting does to the
round trip); ``--priority-study`` only real time at 2 kHz with the controllers at the plant's SCHED_FIFO
priority (the bring-up's) against 10 below it, in interleaved pairs. Usage (after ``scripts/setup.sh``;
``source scripts/env.sh``)::

    python benchmarks/lockstep_rtf.py [--rig-seconds 5] [--repeats 3] [--realtime-seconds 600] [--json out.json]
    python benchmarks/lockstep_rtf.py --transport-study [--repeats 5]
    python benchmarks/lockstep_rtf.py --priority-study [--repeats 3] [--realtime-seconds 20]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SAMPLE_RATE_HZ = 2000.0

#: Controllers of the ``processes_laws`` and real-time configurations.
LAWS = {"right": {"law": "cubic_velocity"}, "left": {"law": "ppf"}}
PASS_THROUGH = {"right": {"law": "zero"}, "left": {"law": "zero"}}


@contextlib.contextmanager
def transport(name: str, extra: dict | None = None):
    """``os.environ`` for this process and its children: ``rig`` or ``default`` transport, plus ``extra``."""
    from tail_common.ros.transport import RIG_TRANSPORT, apply_rig_transport

    saved = dict(os.environ)
    for key in RIG_TRANSPORT:
        os.environ.pop(key, None)
    os.environ["TAIL_TRANSPORT"] = name
    apply_rig_transport()
    os.environ.update(extra or {})
    try:
        yield dict(os.environ)
    finally:
        os.environ.clear()
        os.environ.update(saved)


def _pong(raw: bool, qos_depth: int, best_effort: bool) -> None:
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from tail_common.ros.node_main import make_executor, spin_until_shutdown

    rclpy.init()
    node = Node("bench_pong")
    qos = _qos(qos_depth, best_effort)
    pub = node.create_publisher(JointState, "/bench/pong", qos)
    node.create_subscription(JointState, "/bench/ping", pub.publish, qos, raw=raw)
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


def _qos(depth: int, best_effort: bool):
    from rclpy.qos import ReliabilityPolicy

    from tail_common.ros.qos import LOCKSTEP_QOS

    qos = type(LOCKSTEP_QOS)(history=LOCKSTEP_QOS.history, depth=depth, durability=LOCKSTEP_QOS.durability,
                             reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else LOCKSTEP_QOS.reliability)
    return qos


def pong_process(domain: int, raw: bool, qos_depth: int = 5000, best_effort: bool = False) -> subprocess.Popen:
    """Start the echoing process (environment: this process's)."""
    args = [sys.executable, os.path.abspath(__file__), "--role", "pong", "--qos-depth", str(qos_depth)]
    args += ["--raw"] if raw else []
    args += ["--best-effort"] if best_effort else []
    return subprocess.Popen(args, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)), start_new_session=True)


def wait_matched(node, pub, topic: str = "/bench/pong", timeout_s: float = 30.0) -> None:
    """Spin-free wait until ``pub`` has a subscriber and ``topic`` a publisher (the pong is up)."""
    deadline = time.monotonic() + timeout_s
    while (pub.get_subscription_count() < 1 or node.count_publishers(topic) < 1) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)


def _cpu_s(pid: int | str = "self") -> float:
    """User + system CPU time of a process (all its threads), s."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def ping_pong(round_trips: int, domain: int, raw: bool = True, qos_depth: int = 5000,
              best_effort: bool = False) -> tuple[float, float]:
    """Round trips per second between this process and a pong process (the environment's transport).

    Also returns the CPU time both processes spent per round trip (us): on a shared machine the rate
    says how much CPU the pair got, the CPU time what a round trip costs.
    """
    import rclpy
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from tail_common.ros.node_main import make_executor, spin_until_shutdown

    pong = pong_process(domain, raw, qos_depth, best_effort)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("bench_ping", context=context)
    qos = _qos(qos_depth, best_effort)
    pub = node.create_publisher(JointState, "/bench/ping", qos)
    msg = JointState(name=["right_tail"], position=[1.0], effort=[0.0])
    payload = serialize_message(msg) if raw else msg
    count = [0]
    marks = {}

    def on_pong(m):
        count[0] += 1
        if count[0] == 100:
            marks["start"] = time.perf_counter()
            marks["cpu_start"] = _cpu_s() + _cpu_s(pong.pid)
        if count[0] == round_trips + 100:
            marks["end"] = time.perf_counter()
            marks["cpu_end"] = _cpu_s() + _cpu_s(pong.pid)
            return
        pub.publish(payload)

    node.create_subscription(JointState, "/bench/pong", on_pong, qos, raw=raw)
    ex = make_executor(context)
    ex.add_node(node)
    try:
        wait_matched(node, pub)
        pub.publish(payload)
        deadline = time.monotonic() + 120
        while "end" not in marks and time.monotonic() < deadline:
            # (spun as the nodes spin; a lost best-effort message ends the chain: start it again)
            seen = count[0]
            spin_until_shutdown(ex, context, until=lambda: "end" in marks or time.monotonic() > deadline)
            if best_effort and count[0] == seen:
                pub.publish(payload)
        if "end" not in marks:
            raise RuntimeError("ping-pong did not complete")
        return (round_trips / (marks["end"] - marks["start"]),
                (marks["cpu_end"] - marks["cpu_start"]) / round_trips * 1e6)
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


def in_process(rig_seconds: float, domain: int, per_event: bool = False) -> float:
    """Lockstep steps per second with every node in one executor (the end checked per event: the old spin)."""
    from tail_bringup.graph import END_CHECK_PERIOD_S, InProcessGraph
    from tail_bringup.graph_spec import GraphSpec

    plant = {"duration_s": rig_seconds}
    generator = {"amplitude_g": 3.0, "frequency_hz": 18.0}
    with InProcessGraph(GraphSpec.from_parameters(plant, generator, PASS_THROUGH), domain_id=domain) as g:
        if not g.spin_until(lambda: g.plant.done, timeout_s=600,
                            check_period_s=None if per_event else END_CHECK_PERIOD_S):
            raise RuntimeError("in-process run did not finish")
        return g.plant.rig.k / (g.plant._finished_wall - g.plant._started_wall)


def _plant_final(domain: int, spec, env) -> dict:
    """Run ``spec`` as a process graph; the plant's final /diagnostics values (or its log line's numbers)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from tail_bringup.graph import ProcessGraph
    from tail_common.ros.node_main import make_executor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("bench_diagnostics", context=context)
    final = {}

    def on_diag(msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name.startswith("plant_simulator") and values.get("state") in ("done", "faulted"):
                final.update(values)

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    ex = make_executor(context)
    ex.add_node(node)
    logs = tempfile.mkdtemp(prefix="lockstep_rtf_")
    try:
        with ProcessGraph(spec, env=dict(env, ROS_DOMAIN_ID=str(domain)), log_dir=logs) as g:
            deadline = time.monotonic() + 3600
            while not final and time.monotonic() < deadline and g.processes["plant_simulator"].poll() is None:
                ex.spin_once(timeout_sec=0.05)
            linger = time.monotonic() + 2.0
            while not final and time.monotonic() < linger:
                ex.spin_once(timeout_sec=0.05)
        if final:
            return final
        # The plant's last /diagnostics can be lost as its process exits: its log line has the same numbers.
        with open(os.path.join(logs, "plant_simulator.log")) as f:
            done = re.search(r"run complete: (\d+) samples, [\d.]+ s of rig time in ([\d.]+) s wall", f.read())
        if done is None:
            raise RuntimeError(f"multi-process run did not report completion (logs in {logs})")
        return {"sample": done.group(1), "run_wall_s": done.group(2)}
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def processes(rig_seconds: float, domain: int, controllers: dict, env) -> float:
    """Lockstep steps per second with each node in its own process (read from the plant's diagnostics)."""
    from tail_bringup.graph_spec import GraphSpec

    spec = GraphSpec.from_parameters({"duration_s": rig_seconds, "shutdown_when_done": True},
                                     {"amplitude_g": 3.0, "frequency_hz": 18.0}, controllers)
    final = _plant_final(domain, spec, env)
    return int(final["sample"]) / float(final["run_wall_s"])


def open_loop_recorded(rig_seconds: float, domain: int, rate_hz: float) -> dict:
    """No controller in the loop, recorder pacing the plant, each in its own process: steps/s and the bag's count."""
    from tail_bags.reader import read_bag
    from tail_bringup.graph_spec import GraphSpec
    from tail_bringup.recorded_run import Recording, record_run

    substeps = 2 if rate_hz < 1000 else 1
    spec = GraphSpec.from_parameters({"wait_for_controllers": "none", "rig.sample_rate_hz": rate_hz,
                                      "rig.integrator_substeps": substeps},
                                     {"amplitude_g": 3.0, "frequency_hz": 18.0}, {"right": None, "left": None})
    work = tempfile.mkdtemp(prefix="lockstep_rtf_bag_")
    try:
        run = record_run(spec, Recording(os.path.join(work, "bag"), rig_seconds, processes=True,
                                         log_dir=os.path.join(work, "logs")), domain_id=domain)
        with open(os.path.join(work, "logs", "plant_simulator.log")) as f:
            done = re.search(r"run complete: (\d+) samples, [\d.]+ s of rig time in ([\d.]+) s wall", f.read())
        samples, wall = int(done.group(1)), float(done.group(2))
        data = read_bag(os.path.join(work, "bag"))
        expected = int(round(rig_seconds * rate_hz))
        return {"steps_per_s": samples / wall, "real_time_factor": samples / wall / rate_hz,
                "samples_in_bag": len(data.t_ns), "expected": expected,
                "every_sample": bool(len(data.t_ns) == expected and run.fault is None)}
    finally:
        shutil.rmtree(work, ignore_errors=True)


def realtime(seconds: float, domain: int, rate_hz: float, env, controller_extra: dict | None = None) -> dict:
    """``mode:=realtime`` at ``rate_hz``, each node in its own process: the plant's real-time accounting."""
    from tail_bringup.graph_spec import GraphSpec

    laws = {tail: {**law, **(controller_extra or {})} for tail, law in LAWS.items()}
    spec = GraphSpec.from_parameters({"mode": "realtime", "duration_s": seconds, "shutdown_when_done": True,
                                      "rig.sample_rate_hz": rate_hz},
                                     {"amplitude_g": 3.0, "frequency_hz": 18.0}, laws)
    final = _plant_final(domain, spec, env)
    if "rt_samples" not in final:
        raise RuntimeError("the real-time run's final diagnostics were lost; rerun")
    return {k: v for k, v in final.items() if k.startswith("rt_") or k in ("sample", "run_wall_s", "late_commands")}


def _fmt_runs(values) -> str:
    return ", ".join(f"{x:.0f}" for x in values)


def transport_study(args) -> None:
    """Ping-pong under each middleware setting, interleaved."""
    variants = {
        "default (asynchronous publication, UDP + shared memory)": ("default", {}, {}),
        "rig: synchronous publication": ("rig", {}, {}),
        "synchronous, UDPv4 only (the tests' transport)": ("rig", {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}, {}),
        "synchronous, shared memory only": ("rig", {"FASTDDS_BUILTIN_TRANSPORTS": "SHM"}, {}),
        "synchronous, history depth 10 instead of 5000": ("rig", {}, {"qos_depth": 10}),
        "synchronous, best effort": ("rig", {}, {"best_effort": True}),
        "synchronous, SingleThreadedExecutor": ("rig", {"TAIL_EXECUTOR": "single"}, {}),
        "default, message objects instead of bytes": ("default", {}, {"raw": False}),
    }
    runs = {name: [] for name in variants}
    cpu = {name: [] for name in variants}
    for _ in range(args.repeats):
        for name, (kind, extra, kwargs) in variants.items():
            with transport(kind, extra):
                rate, cpu_us = ping_pong(args.round_trips, args.domain, **kwargs)
            runs[name].append(rate)
            cpu[name].append(cpu_us)
    default = "default (asynchronous publication, UDP + shared memory)"
    base, base_cpu = statistics.median(runs[default]), statistics.median(cpu[default])
    print(f"ping-pong between two processes, JointState bytes unless named, {args.repeats} interleaved runs (median; "
          "all runs in brackets): round trips/s, and CPU time of both processes per round trip")
    for name, values in runs.items():
        m, c = statistics.median(values), statistics.median(cpu[name])
        print(f"  {name:58s} {m:7.0f}/s x{m / base:4.2f}  CPU {c:5.0f} us x{c / base_cpu:4.2f}  "
              f"[{_fmt_runs(values)}] [{_fmt_runs(cpu[name])}]")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"transport_study": runs, "cpu_us_per_round_trip": cpu}, f, indent=2)


def priority_study(args) -> None:
    """Real time at 2 kHz: controllers at the plant's SCHED_FIFO priority against 10 below it, paired runs."""
    from tail_plant_sim.settings import PlantNodeSettings

    plant_priority = PlantNodeSettings().realtime_priority
    variants = {f"controllers at the plant's priority ({plant_priority}, the bring-up's)": {},
                f"controllers 10 below it ({plant_priority - 10})": {"realtime_priority": plant_priority - 10}}
    seconds = args.realtime_seconds or 20.0
    late = {name: [] for name in variants}
    with transport("rig") as env:
        for _ in range(args.repeats):
            for name, extra in variants.items():
                r = realtime(seconds, args.domain, SAMPLE_RATE_HZ, env, extra)
                late[name].append(100 * float(r["rt_missed_fraction"]))
    print(f"real time at {SAMPLE_RATE_HZ:g} Hz, own processes, cubic + PPF, {args.repeats} interleaved pairs of "
          f"{seconds:g} s: % of samples with a late command (median; all runs in brackets)")
    for name, values in late.items():
        print(f"  {name:58s} {statistics.median(values):6.2f} %  [{', '.join(f'{v:.2f}' for v in values)}]")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"priority_study": late}, f, indent=2)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--role", default="bench", choices=("bench", "pong"), help=argparse.SUPPRESS)
    p.add_argument("--raw", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--best-effort", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--qos-depth", type=int, default=5000, help=argparse.SUPPRESS)
    p.add_argument("--rig-seconds", type=float, default=5.0, help="rig time per lockstep run (default 5 s)")
    p.add_argument("--open-loop-seconds", type=float, default=20.0, help="rig time per recorded open-loop run")
    p.add_argument("--realtime-seconds", type=float, default=0.0,
                   help="wall time of each real-time run (0 = skip; the README's figures: 600)")
    p.add_argument("--round-trips", type=int, default=20000, help="ping-pong round trips per run")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repetitions (median reported)")
    p.add_argument("--transport-study", action="store_true", help="only the ping-pong variants of each setting")
    p.add_argument("--priority-study", action="store_true",
                   help="only real time at 2 kHz, controllers at the plant's priority against 10 below it "
                        "(--repeats pairs of --realtime-seconds, default 20 s)")
    p.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "61")))
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args()
    if args.role == "pong":
        _pong(args.raw, args.qos_depth, args.best_effort)
        return
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"load at start: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    if args.transport_study or args.priority_study:
        (transport_study if args.transport_study else priority_study)(args)
        print(f"load at end: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
        return
    keys = ("ping_pong_objects_default", "ping_pong_default", "ping_pong", "in_process", "in_process_per_event",
            "processes_default",
            "processes", "processes_laws", "open_loop_500", "open_loop_2000")
    runs = {k: [] for k in keys}
    details = {"open_loop_500": [], "open_loop_2000": []}
    for _ in range(args.repeats):
        with transport("default") as env:
            runs["ping_pong_objects_default"].append(ping_pong(args.round_trips, args.domain, raw=False)[0])
            runs["ping_pong_default"].append(ping_pong(args.round_trips, args.domain)[0])
            runs["processes_default"].append(processes(args.rig_seconds, args.domain, PASS_THROUGH, env))
        with transport("rig") as env:
            runs["ping_pong"].append(ping_pong(args.round_trips, args.domain)[0])
            runs["in_process"].append(in_process(args.rig_seconds, args.domain))
            runs["in_process_per_event"].append(in_process(args.rig_seconds, args.domain, per_event=True))
            runs["processes"].append(processes(args.rig_seconds, args.domain, PASS_THROUGH, env))
            runs["processes_laws"].append(processes(args.rig_seconds, args.domain, LAWS, env))
            for rate in (500, 2000):
                r = open_loop_recorded(args.open_loop_seconds, args.domain, float(rate))
                details[f"open_loop_{rate}"].append(r)
                runs[f"open_loop_{rate}"].append(r["steps_per_s"])
    med = {k: statistics.median(v) for k, v in runs.items()}
    realtime_runs = {}
    if args.realtime_seconds > 0:
        with transport("rig") as env:
            for rate in (1000.0, 2000.0):
                realtime_runs[f"realtime_{rate:g}"] = realtime(args.realtime_seconds, args.domain, rate, env)

    bound, bound_default = med["ping_pong"], med["ping_pong_default"]
    print(f"lockstep at {SAMPLE_RATE_HZ:.0f} Hz, plant + generator + 2 controllers (pass-through unless named), "
          f"{args.repeats} interleaved runs of {args.rig_seconds:g} s rig time (median; all runs in brackets)")
    print(f"  round-trip bound, rig's settings (bytes, synchronous): {bound:7.0f} round trips/s  "
          f"[{_fmt_runs(runs['ping_pong'])}]")
    print(f"  round-trip bound, middleware defaults (bytes):        {bound_default:7.0f} round trips/s  "
          f"[{_fmt_runs(runs['ping_pong_default'])}]")
    print(f"  round-trip bound, defaults, message objects (before): {med['ping_pong_objects_default']:7.0f} round "
          f"trips/s  [{_fmt_runs(runs['ping_pong_objects_default'])}]")
    rows = (("in_process", "all in one process", bound),
            ("in_process_per_event", "one process, end checked per event", bound),
            ("processes", "each in its own process", bound),
            ("processes_laws", "cubic + PPF, own processes", bound),
            ("processes_default", "own processes, default transport", bound_default))
    for key, label, ref in rows:
        rate = med[key]
        print(f"  {label:34s}: {rate:7.0f} steps/s = {rate / SAMPLE_RATE_HZ:5.2f} x real time = "
              f"{rate / ref:4.2f} x the bound with the same settings  [{_fmt_runs(runs[key])}]")
    print(f"  real controllers / pass-through controllers (each in its own process): "
          f"{med['processes_laws'] / med['processes']:.2f}")
    for rate in (500, 2000):
        key = f"open_loop_{rate}"
        every = all(d["every_sample"] for d in details[key])
        print(f"  open loop, no controller, recorder pacing, own processes, {rate} Hz: {med[key]:7.0f} steps/s = "
              f"{med[key] / rate:5.2f} x real time; every sample in the bag in every run: {'yes' if every else 'NO'}"
              f"  [{_fmt_runs(runs[key])}]")
    for key, r in realtime_runs.items():
        print(f"  {key.replace('_', ' at ')} Hz, {args.realtime_seconds:g} s, own processes, cubic + PPF: "
              f"{r['rt_samples']} samples, {r['rt_missed_samples']} with a late command "
              f"({100 * float(r['rt_missed_fraction']):.4f} %), late per tail right {r['rt_late_right']} / left "
              f"{r['rt_late_left']}, longest miss streak {r['rt_longest_miss_streak']}, longest stall "
              f"{float(r['rt_longest_stall_us']):.0f} us ({r['rt_stalled_samples']} samples a period late)")
        print(f"    latency sample published -> command received (us): p50 {r['rt_latency_p50_us']}, "
              f"p90 {r['rt_latency_p90_us']}, p99 {r['rt_latency_p99_us']}, p99.9 {r['rt_latency_p99.9_us']}, "
              f"max {float(r['rt_latency_max_us']):.0f}, mean {float(r['rt_latency_mean_us']):.0f}")
        print(f"    histogram (lower edge us:count): {r['rt_latency_histogram_us']}")
    print(f"load at end: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": runs, "median": med, "open_loop": details, "realtime": realtime_runs,
                       "sample_rate_hz": SAMPLE_RATE_HZ}, f, indent=2)


if __name__ == "__main__":
    main()
