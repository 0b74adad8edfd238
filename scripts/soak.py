"""Soak test: the rig's graph, every node in its own process, for a long time; memory growth and desync.

    source scripts/env.sh && python scripts/soak.py --minutes 30

Runs the plant (lockstep at the rig's 2 kHz, until stopped), the excitation
generator (the main job's parametric resonance: 3 g at 18 Hz, the right tail
plucked) and both controllers (cubic velocity feedback on the right tail, PPF
on the left) as the installed executables, each in its own process
(``tail_bringup.graph.ProcessGraph``), on a private ROS domain, for
``--minutes`` of wall time. Every ``--sample-s`` it samples each process's
resident memory (``VmRSS``, /proc) and keeps the latest ``/diagnostics`` of
the plant and the controllers. At the end it prints, per process, the RSS
after the warm-up (the first sample after ``--warmup-s``), at the end, the
growth and its rate per hour; and the graph's health: samples, rig time,
steps/s, the plant's timeouts, resends, stale/foreign/conflicting commands,
limited commands, stalls and whether the lockstep stayed valid, and the
controllers' dropped samples and watchdog trips. "Desync" is any of: a
command or excitation timeout, an invalid lockstep, a conflicting command,
a controller's watchdog trip or dropped sample (a resend -- an
answer 0.1 s late, repaired by the protocol -- is counted, not a desync).

Exit code 0 when the run stayed in sync (the figures are the result either
way), 1 when it did not.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time

REPO = pathlib.Path(__file__).resolve().parents[1]


def _rss_mb(pid: int) -> float | None:
    try:
        for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _parse(argv):
    p = argparse.ArgumentParser(prog="soak", description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0, help="wall time to run (default 30)")
    p.add_argument("--sample-s", type=float, default=10.0, help="RSS and diagnostics sampling period, s")
    p.add_argument("--warmup-s", type=float, default=60.0, help="RSS growth is measured from this wall time on")
    p.add_argument("--domain-id", type=int, default=(os.getpid() % 90) + 5, help="private ROS domain id")
    p.add_argument("--json", help="also write the figures to this JSON file")
    args = p.parse_args(argv)
    if not (args.minutes > 0 and args.sample_s > 0 and args.warmup_s >= 0):
        p.error("--minutes and --sample-s must be > 0, --warmup-s >= 0")
    return args


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from tail_bringup.graph import ProcessGraph
    from tail_bringup.graph_spec import GraphSpec
    from tail_common.ros.node_main import make_executor
    from tail_excitation.programs import PluckEvent, sine_program, write_program

    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    work = pathlib.Path(tempfile.mkdtemp(prefix="tail_soak_"))
    program_file = work / "program.yaml"
    write_program(program_file, sine_program(3.0, 18.0, plucks=(PluckEvent(0.5, "right", 5.0),)))
    spec = GraphSpec.from_parameters({"duration_s": 0.0}, {"program_file": str(program_file)},
                                     {"right": {"law": "cubic_velocity"}, "left": {"law": "ppf"}})
    diagnostics: dict[str, dict] = {}

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            diagnostics[status.name] = {"level": int.from_bytes(status.level, "little")
                                        if isinstance(status.level, bytes) else int(status.level),
                                        "message": status.message, **{v.key: v.value for v in status.values}}

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=args.domain_id)
    monitor = Node("soak_monitor", context=context)
    monitor.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 100)
    executor = make_executor(context)
    executor.add_node(monitor)
    rss: dict[str, list[tuple[float, float]]] = {}
    wall0 = time.monotonic()
    end = wall0 + 60.0 * args.minutes
    print(f"soak: {args.minutes:g} min, every node in its own process, domain {args.domain_id}, logs in {work}",
          file=sys.stderr, flush=True)
    with ProcessGraph(spec, env=env, log_dir=str(work)) as graph:
        pids = {name: proc.pid for name, proc in graph.processes.items()}
        next_sample = wall0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
            dead = {name: p.returncode for name, p in graph.processes.items() if p.poll() is not None}
            if dead:
                print(f"soak: process exited during the run: {dead}", file=sys.stderr)
                break
            now = time.monotonic()
            if now >= next_sample:
                next_sample += args.sample_s
                for name, pid in pids.items():
                    value = _rss_mb(pid)
                    if value is not None:
                        rss.setdefault(name, []).append((now - wall0, value))
                plant = diagnostics.get("plant_simulator: rig", {})
                print(f"  {now - wall0:7.0f} s wall: rig {float(plant.get('rig_time_s', 0)):8.1f} s, "
                      f"{plant.get('steps_per_s', '-')} steps/s, RSS "
                      + ", ".join(f"{n} {v[-1][1]:.1f}" for n, v in rss.items()) + " MB", file=sys.stderr,
                      flush=True)
        wall = time.monotonic() - wall0
        for _ in range(30):  # the last diagnostics (1 s period)
            executor.spin_once(timeout_sec=0.1)
        codes = graph.close()
    executor.shutdown()
    monitor.destroy_node()
    rclpy.shutdown(context=context)

    plant = diagnostics.get("plant_simulator: rig", {})
    controllers = {t: diagnostics.get(f"tail_controller: {t}", {}) for t in ("right", "left")}
    figures = {"wall_s": wall, "exit_codes": codes, "rss_mb": {}, "plant": plant, "controllers": controllers}
    print(f"\nsoak: {wall / 60:.1f} min wall, every node in its own process (exit codes {codes})")
    print(f"{'process':22s} {'RSS after warm-up':>18s} {'RSS at end':>11s} {'growth':>9s} {'per hour':>9s}")
    for name, series in rss.items():
        after = [v for t, v in series if t >= args.warmup_s] or [series[-1][1]]
        t_after = next((t for t, _ in series if t >= args.warmup_s), series[-1][0])
        growth = series[-1][1] - after[0]
        hours = max(series[-1][0] - t_after, 1e-9) / 3600.0
        figures["rss_mb"][name] = {"after_warmup": after[0], "end": series[-1][1], "growth": growth,
                                   "growth_per_hour": growth / hours, "peak": max(v for _, v in series)}
        print(f"{name:22s} {after[0]:15.1f} MB {series[-1][1]:8.1f} MB {growth:+6.1f} MB {growth / hours:+6.1f} MB")
    keys = ("sample", "rig_time_s", "steps_per_s", "command_timeouts_right", "command_timeouts_left", "resends",
            "stale_commands", "late_commands", "foreign_commands", "conflicting_commands", "bad_commands",
            "excitation_timeouts", "stalls", "longest_stall_s", "lockstep_valid", "invalid_reason")
    print("plant: " + ", ".join(f"{k} {plant.get(k, '-')}" for k in keys))
    limited = {k: v for k, v in plant.items()
               if k.startswith(("clipped_commands_", "slew_limited_", "invalid_commands_"))}
    print("plant hardware limiter: " + ", ".join(f"{k} {v}" for k, v in sorted(limited.items())))
    ckeys = ("samples", "stale_samples", "unexpected_samples", "foreign_samples", "bad_samples", "watchdog_trips",
             "segment_wait_timeouts", "stalls", "longest_stall_s", "peak_voltage_v")
    for tail, c in controllers.items():
        print(f"{tail} controller ({c.get('law', '-')}): " + ", ".join(f"{k} {c.get(k, '-')}" for k in ckeys))

    def count(d, k):
        try:
            return float(d.get(k, 0) or 0)
        except ValueError:
            return 0.0

    # (A resend -- an answer 0.1 s late -- and the stale duplicate answer it brings are the protocol working.)
    desync = (sum(count(plant, k) for k in ("command_timeouts_right", "command_timeouts_left", "conflicting_commands",
                                            "excitation_timeouts"))
              + sum(count(c, k) for c in controllers.values()
                    for k in ("watchdog_trips", "stale_samples", "unexpected_samples", "foreign_samples"))
              + (plant.get("lockstep_valid") != "true"))
    figures["desync_events"] = desync
    print(f"desync: {'none' if not desync else f'{desync:g} events (see the counters above)'}")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0 if not desync and plant else 1


if __name__ == "__main__":
    raise SystemExit(main())
