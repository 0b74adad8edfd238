"""Where the time of one lockstep step goes: per-operation costs and per-process CPU, in one run.

Part 1, per operation (each timed in a loop in this process, median of ``--repeats`` rounds; the
publishes go to a matched subscriber in another process, as on the rig):

* the plant's science: ``RigSimulator.measure`` (plucks, gage noise, acquisition filters) and
  ``advance`` (RK4 over the interval, at 2 kHz with 1 substep and at the identification's 500 Hz
  with 2);
* the controller core's ``step`` (pass-through, cubic velocity feedback, PPF);
* one message through rclpy's objects -- build a ``JointState`` with its stamp and arrays,
  ``serialize_message``, ``deserialize_message`` (what a typed publish and take convert), a typed
  publish -- against the same through :mod:`tail_common.cdr` (encode, decode, publish the bytes);
* ``/clock`` and the controllers' ``power`` message, per step at their rates;
* a full garbage collection of a node process's objects, with and without ``gc.freeze``.

Part 2, the graph: each node in its own process for ``--rig-seconds`` of lockstep at 2 kHz
(pass-through controllers), with the middleware's default settings and with the rig's
(:mod:`tail_common.ros.transport`); per process the CPU time per step (user + system, from
``/proc``) and the context switches per step (voluntary: the process waited for a message;
involuntary: it was preempted), beside the wall time per step.

Usage (``source scripts/env.sh``)::

    python benchmarks/step_breakdown.py [--repeats 5] [--rig-seconds 10] [--json out.json]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from lockstep_rtf import pong_process, wait_matched  # noqa: E402


def _cost_us(fn, n: int, repeats: int) -> float:
    """Median over ``repeats`` rounds of the mean cost of ``fn()`` (us)."""
    fn()
    rounds = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        rounds.append((time.perf_counter() - t) / n * 1e6)
    return statistics.median(rounds)


def operations(repeats: int, domain: int) -> dict[str, float]:
    """Part 1: cost of each operation of a step (us)."""
    import rclpy
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from tail_common import cdr
    from tail_common.parameters import load_plant_parameters
    from tail_common.ros.qos import LOCKSTEP_QOS
    from tail_common.ros.stamps import stamp_from_ns
    from tail_common.ros.transport import apply_rig_transport
    from tail_common.segments import decode, encode
    from tail_controllers.core import make_controllers
    from tail_excitation.generator_settings import GeneratorSettings, program_from_settings
    from tail_model.rig import RigConfig, RigSimulator

    out: dict[str, float] = {}
    params = load_plant_parameters()
    program = program_from_settings(GeneratorSettings(amplitude_g=3.0, frequency_hz=18.0))
    for rate, substeps in ((2000.0, 1), (500.0, 2)):
        rig = RigSimulator(params, RigConfig(sample_rate_hz=rate, integrator_substeps=substeps))
        rig.push_segment(next(iter(program.segments())))
        out[f"plant measure ({rate:g} Hz)"] = _cost_us(rig.measure, 2000, repeats)
        out[f"plant advance ({rate:g} Hz, {substeps} RK4 substep{'s' if substeps > 1 else ''})"] = _cost_us(
            lambda: rig.advance((0.0, 0.0)), 2000, repeats)
    for law in ("zero", "cubic_velocity", "ppf"):
        core = make_controllers(params, RigConfig(), {"law": law}, tails=("right",))["right"]
        core.push_segment(decode(encode(next(iter(program.segments())))))
        k = [0]

        def step(core=core, k=k):
            k[0] += 1
            return core.step(k[0] * 500_000, 1.0)
        out[f"controller core step ({law})"] = _cost_us(step, 2000, repeats)

    apply_rig_transport()
    pong = pong_process(domain, raw=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("breakdown", context=context)
    try:
        pub = node.create_publisher(JointState, "/bench/ping", LOCKSTEP_QOS)
        wait_matched(node, pub)
        msg = JointState(name=["right_tail"])
        msg.header.frame_id = "right_tail_gage"
        k = [0]

        def build():
            k[0] += 1
            msg.header.stamp = stamp_from_ns(k[0] * 500_000)
            msg.position = [1.25]
            msg.effort = [-2.5]
        out["rclpy: build a JointState (stamp, position, effort)"] = _cost_us(build, 5000, repeats)
        data = serialize_message(msg)
        out["rclpy: serialize_message(JointState)"] = _cost_us(lambda: serialize_message(msg), 5000, repeats)
        out["rclpy: deserialize_message(JointState) (a typed take)"] = _cost_us(
            lambda: deserialize_message(data, JointState), 5000, repeats)
        out["rclpy: publish a JointState object"] = _cost_us(lambda: pub.publish(msg), 5000, repeats)
        encoder = cdr.JointStateEncoder("right_tail_gage", "right_tail")
        out["cdr: encode a JointState"] = _cost_us(lambda: encoder.encode(123_000_000, 1.25, -2.5), 5000, repeats)
        out["cdr: decode a JointState"] = _cost_us(lambda: cdr.decode_joint_state(data), 5000, repeats)
        out["rclpy: publish serialized bytes"] = _cost_us(lambda: pub.publish(data), 5000, repeats)
        from rosgraph_msgs.msg import Clock

        clock_pub = node.create_publisher(Clock, "/bench/clock", 10)
        out["/clock typed, per step at 1 in 10 samples (before)"] = _cost_us(
            lambda: clock_pub.publish(Clock(clock=stamp_from_ns(5_000_000))), 2000, repeats) / 10
        out["/clock bytes, per step at 1 in 100 samples (now)"] = _cost_us(
            lambda: clock_pub.publish(cdr.encode_clock(5_000_000)), 2000, repeats) / 100
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
        pong.send_signal(2)
        pong.wait(timeout=10)
    objects = len(gc.get_objects())
    t = time.perf_counter()
    gc.collect()
    out[f"full gc.collect() of this process ({objects} tracked objects), ms"] = (time.perf_counter() - t) * 1e3
    gc.freeze()
    t = time.perf_counter()
    gc.collect()
    out["full gc.collect() after gc.freeze(), ms"] = (time.perf_counter() - t) * 1e3
    gc.unfreeze()
    return out


def _cpu_s(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _switches(pid: int) -> tuple[int, int]:
    vol = invol = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            for line in open(f"/proc/{pid}/task/{tid}/status"):
                if line.startswith("voluntary_ctxt_switches"):
                    vol += int(line.split()[1])
                elif line.startswith("nonvoluntary_ctxt_switches"):
                    invol += int(line.split()[1])
        except OSError:
            pass
    return vol, invol


def graph_cpu(rig_seconds: float, domain: int, transport: str) -> dict:
    """Part 2: per-process CPU and context switches per step over the middle of a process-graph run."""
    from tail_bringup.graph import ProcessGraph
    from tail_bringup.graph_spec import GraphSpec

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), TAIL_TRANSPORT=transport)
    spec = GraphSpec.from_parameters({"duration_s": rig_seconds, "shutdown_when_done": True},
                                     {"amplitude_g": 3.0, "frequency_hz": 18.0},
                                     {"right": {"law": "zero"}, "left": {"law": "zero"}})
    logs = tempfile.mkdtemp(prefix="step_breakdown_")
    with ProcessGraph(spec, env=env, log_dir=logs) as g:
        log = os.path.join(logs, "plant_simulator.log")
        pids = {name: p.pid for name, p in g.processes.items()}
        # Wait for the run to be under way -- the generator logs its first step when the plant asks for it --
        # and a little more: the window must hold no start-up (imports alone cost each process about a
        # second of CPU; an earlier version of this script, which took growing plant CPU for the start,
        # charged it to the steps).
        generator_log = os.path.join(logs, "excitation_generator.log")
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            time.sleep(0.1)
            with open(generator_log, errors="replace") as f:
                if "step 1/" in f.read():
                    break
        else:
            raise RuntimeError(f"the run did not start (logs in {logs})")
        time.sleep(0.5)
        cpu0 = {n: _cpu_s(p) for n, p in pids.items()}
        sw0 = {n: _switches(p) for n, p in pids.items()}
        t0 = time.monotonic()
        time.sleep(rig_seconds / 4)
        cpu1 = {n: _cpu_s(p) for n, p in pids.items()}
        sw1 = {n: _switches(p) for n, p in pids.items()}
        t1 = time.monotonic()
        g.wait_plant(600)
    with open(log) as f:
        done = re.search(r"run complete: (\d+) samples, [\d.]+ s of rig time in ([\d.]+) s wall", f.read())
    if done is None:
        raise RuntimeError(f"the plant did not complete (logs in {logs})")
    rate = int(done.group(1)) / float(done.group(2))
    steps = rate * (t1 - t0)
    return {"steps_per_s": rate, "wall_us_per_step": 1e6 / rate,
            "processes": {n: {"cpu_us_per_step": 1e6 * (cpu1[n] - cpu0[n]) / steps,
                              "voluntary_switches_per_step": (sw1[n][0] - sw0[n][0]) / steps,
                              "involuntary_switches_per_step": (sw1[n][1] - sw0[n][1]) / steps}
                          for n in pids}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="timing rounds per operation (median)")
    p.add_argument("--rig-seconds", type=float, default=10.0, help="rig time of each process-graph run")
    p.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "62")))
    p.add_argument("--json", help="also write the results here")
    args = p.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"load: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    ops = operations(args.repeats, args.domain)
    print("per operation (us; median of rounds)")
    for name, value in ops.items():
        print(f"  {name:70s} {value:8.2f}")
    graphs = {t: graph_cpu(args.rig_seconds, args.domain, t) for t in ("default", "rig")}
    for transport, g in graphs.items():
        print(f"each node in its own process, 2 kHz lockstep, {transport} transport: {g['steps_per_s']:.0f} steps/s, "
              f"{g['wall_us_per_step']:.0f} us wall per step")
        for name, v in g["processes"].items():
            print(f"  {name:22s} CPU {v['cpu_us_per_step']:6.0f} us/step   switches/step: voluntary "
                  f"{v['voluntary_switches_per_step']:4.1f}, involuntary {v['involuntary_switches_per_step']:4.2f}")
    print(f"load: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"operations": ops, "graphs": graphs}, f, indent=2)


if __name__ == "__main__":
    main()
