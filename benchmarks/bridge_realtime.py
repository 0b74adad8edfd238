"""Acceptance check 1 of the rig bridge: the main experiment through bridge + emulated target in real time
gives the lockstep simulation's steady amplitudes, and how many commands were late.

    source scripts/env.sh && python benchmarks/bridge_realtime.py                 # 2 kHz, 30 s per run
    python benchmarks/bridge_realtime.py --duration-s 40 --laws zero cubic_velocity --out out/bridge_realtime.json

For each law (``zero`` = open loop, ``cubic_velocity`` = the main job's cubic feedback) it runs the main
job's experiment (3 g at 18 Hz on the shaker, the right tail plucked by 5 ue at 0.5 s) twice through the
same :class:`~tail_bringup.graph_spec.GraphSpec`:

* the baseline: ``rig = "sim"``, the lockstep plant simulator in one process (deterministic);
* ``rig = "emulator"``: the emulated target (wall-clock paced at the calibration's rate), the bridge, the
  arming step and both controllers, each in its own process (:class:`~tail_bringup.graph.ProcessGraph`),
  recorded by a collector in this process.

It reports each tail's steady amplitude at half the excitation frequency (least-squares fit over the last
``--window-s`` of rig time, as the main job's report), the relative difference emulator vs lockstep
(target: within 2 %), and the bridge's real-time account from its last ``/diagnostics`` (per tail the
samples whose command did not reach the wire before the next sample came in, the latency percentiles).

Lost samples, before and after (``--configs``; issue 11's lost samples under load): each law's emulator
run is repeated in each configuration, in the same process, one after the other, and the lost samples and
late commands are reported per configuration and as a ratio against the first one:

* ``os_default``: bridge and emulated target as they were -- the OS's default UDP receive buffer, the
  default time-sharing scheduler, no locked memory (``receive_buffer_bytes`` 0, ``realtime_priority`` 0,
  ``lock_memory`` false on both);
* ``realtime``: a 4 MiB receive buffer, SCHED_FIFO 50 and locked memory for the bridge and the emulated
  target (the plant simulator's real-time defaults); the controllers under the default scheduler
  (``realtime_priority`` 0, no locked memory: set on them explicitly);
* ``realtime_controllers`` (the bring-up's defaults): as ``realtime``, and the controllers under the bridge's
  SCHED_FIFO priority with locked memory (a bridge's bring-up hands them its scheduling,
  :func:`tail_bringup.graph.node_specs`).

Per run it also reports the kernel's count of datagrams dropped on the bridge's socket (``kernel_drops``,
from ``/proc/net/udp``; the measurement that tells a full receive buffer from loss elsewhere) and the
machine's UDP ``RcvbufErrors`` over the run (``/proc/net/snmp``, every socket on the machine: DDS too).

    bash /work/shared/tools/with_load.sh python benchmarks/bridge_realtime.py --laws zero --duration-s 20 \
        --configs os_default realtime realtime_controllers --skip-lockstep \
        --out benchmarks/results/bridge_lost_samples.json

Choices: the emulated target runs with its default noise (1 mV gage conditioner, 0.002 g accelerometer)
and no emulated network impairment; the two runs' noise differs (other generators), so the comparison is
of the steady amplitudes, not of sample values. What is deterministic is the lockstep baseline; the real-
time run's late commands depend on the machine's load (this is a benchmark, not a test).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray

from tail_bringup.graph import InProcessGraph, ProcessGraph
from tail_bringup.graph_spec import ControllerSpec, GraphSpec, PlantSpec
from tail_bringup.main_job import parametric_resonance_program, realtime_account
from tail_common.parameters import TAILS
from tail_common.ros.collector import SampleCollector
from tail_common.ros.node_main import make_executor
from tail_common.signal_fits import harmonic_fit
from tail_excitation.generator_settings import GeneratorSettings
from tail_excitation.programs import write_program
from tail_rig_bridge.bridge_node import RUN_ACCOUNT_PREFIX
from tail_rig_bridge.bridge_node import STATUS_NAME as BRIDGE_STATUS

AMPLITUDE_G, FREQUENCY_HZ, PLUCK_UE, PLUCK_AT_S = 3.0, 18.0, 5.0, 0.5
RESPONSE_HZ = 0.5 * FREQUENCY_HZ


#: The OS settings of the bridge and the emulated target before issue 11's lost-samples work.
OS_DEFAULT = {"receive_buffer_bytes": 0, "realtime_priority": 0, "lock_memory": False}
#: The controllers under the default scheduler (a bridge's bring-up runs them under its real-time scheduling).
CONTROLLERS_OS_DEFAULT = {"realtime_priority": 0, "lock_memory": False}
#: Configurations of the emulator run (module docstring): (bridge and target settings, controller settings).
CONFIGS = {"os_default": (OS_DEFAULT, CONTROLLERS_OS_DEFAULT), "realtime": ({}, CONTROLLERS_OS_DEFAULT),
           "realtime_controllers": ({}, {})}
#: The bridge's /diagnostics values reported beside the real-time account.
LOSS_KEYS = ("gaps", "kernel_drops", "receive_buffer_granted_bytes", "sample")


def _graph(law: str, duration_s: float, program_file: pathlib.Path, rig: str, rate_hz: float,
           calibration_file: pathlib.Path, config: str = "realtime") -> GraphSpec:
    os_settings, controller_os = CONFIGS[config]
    controller = {"law": law, **(controller_os if rig != "sim" else {})}
    plant = {"duration_s": duration_s, "shutdown_when_done": True, "rig.seed": 0, "rig.sample_rate_hz": rate_hz}
    return GraphSpec(PlantSpec.from_parameters(plant), GeneratorSettings(program_file=str(program_file)),
                     {t: ControllerSpec(controller) for t in TAILS}, rig=rig,
                     bridge={"calibration_file": str(calibration_file), **os_settings} if rig != "sim" else {},
                     target=dict(os_settings) if rig == "emulator" else {})


def udp_rcvbuf_errors() -> int | None:
    """The machine's UDP ``RcvbufErrors`` so far (``/proc/net/snmp``; every socket), None if not Linux."""
    try:
        lines = [line.split() for line in open("/proc/net/snmp") if line.startswith("Udp:")]
        return int(lines[1][lines[0].index("RcvbufErrors")])
    except (OSError, ValueError, IndexError):
        return None


def write_calibration(path: pathlib.Path, rate_hz: float) -> pathlib.Path:
    """The shipped calibration at ``rate_hz`` (the target's sample clock), for the bridge and the target."""
    import dataclasses

    from tail_bringup.emulated_rig import write_calibration as write
    from tail_rig_bridge.calibration import load_calibration

    return write(path, dataclasses.replace(load_calibration(), sample_rate_hz=rate_hz))  # (checked by reading back)


def _amplitudes(record, window_s: float) -> dict:
    t = record.t_s
    last = t > t[-1] - window_s
    return {tail: harmonic_fit(t[last], record.strain_ue[last, i], RESPONSE_HZ).amplitude
            for i, tail in enumerate(TAILS)}


def run_lockstep(law: str, duration_s: float, program_file: pathlib.Path, window_s: float, rate_hz: float,
                 calibration_file: pathlib.Path) -> dict:
    """The baseline: the lockstep plant simulator, in one process."""
    graph = _graph(law, duration_s, program_file, "sim", rate_hz, calibration_file)
    with InProcessGraph(graph, extra=(lambda c: SampleCollector(context=c),)) as g:
        if not g.spin_until(lambda: g.plant.done, timeout_s=20 * duration_s + 120):
            raise RuntimeError("the lockstep run did not finish")
        collector = g.extra[0]
        g.spin_until(lambda: min(len(collector._command[t]) for t in TAILS) >= g.plant.rig.k, timeout_s=5,
                     stop_when_done=False)
        record = collector.record()
    return {"samples": len(record.t_ns), "amplitude_ue": _amplitudes(record, window_s)}


def run_emulator(law: str, duration_s: float, program_file: pathlib.Path, window_s: float, log_dir: str,
                 rate_hz: float, calibration_file: pathlib.Path, config: str = "realtime") -> dict:
    """Through the emulated target and the bridge, every node in its own process, in real time."""
    spec = _graph(law, duration_s, program_file, "emulator", rate_hz, calibration_file, config).with_session()
    context = rclpy.Context()
    rclpy.init(context=context)
    collector = SampleCollector(context=context, session_id=spec.plant.session_id)
    bridge_status: dict = {}

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name == BRIDGE_STATUS:
                bridge_status.clear()
                bridge_status.update({v.key: v.value for v in status.values}, message=status.message)

    collector.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    executor = make_executor(context)
    executor.add_node(collector)
    wall0 = time.monotonic()
    rcvbuf_errors0 = udp_rcvbuf_errors()
    try:
        with ProcessGraph(spec, log_dir=log_dir) as graph:
            code = graph.spin_until_plant_exits(executor, timeout_s=duration_s * 3 + 120, linger_s=2.0)
            codes = graph.close()
        if code != 0:
            raise RuntimeError(f"the bridge exited with {code} ({codes}); logs in {log_dir}")
        record = collector.record()
    finally:
        executor.shutdown()
        collector.destroy_node()
        rclpy.shutdown(context=context)
    rcvbuf_errors1 = udp_rcvbuf_errors()
    account = {**realtime_account(bridge_status), **{k: _number(bridge_status.get(k)) for k in LOSS_KEYS},
               "state": bridge_status.get("state")}
    # the bridge's own end-of-run line over its last /diagnostics seen here (this process may be starved)
    account["end_of_run"] = run_account(pathlib.Path(log_dir) / "rig_bridge.log")
    return {"config": config, "samples": len(record.t_ns), "wall_s": time.monotonic() - wall0,
            "machine_udp_rcvbuf_errors": (None if rcvbuf_errors0 is None or rcvbuf_errors1 is None
                                          else rcvbuf_errors1 - rcvbuf_errors0),
            "amplitude_ue": _amplitudes(record, window_s), "bridge": account}


def run_account(log_file: pathlib.Path) -> dict | None:
    """The counts of the bridge's end-of-run log line (``run account: key=value ...``), None if absent."""
    try:
        lines = [line for line in log_file.read_text(errors="replace").splitlines() if RUN_ACCOUNT_PREFIX in line]
    except OSError:
        return None
    if not lines:
        return None
    pairs = (item.split("=", 1) for item in lines[-1].split(RUN_ACCOUNT_PREFIX, 1)[1].split())
    return {k: _number(v) for k, v in pairs}


def _number(text):
    """An integer /diagnostics value as a number (None when absent or empty)."""
    try:
        return int(text)
    except (TypeError, ValueError):
        return None


def loss_figures(run: dict) -> dict:
    """Samples lost (of the run's samples) and commands late (of the samples published) in one emulator run.

    From the bridge's end-of-run line when it wrote one, else from its last /diagnostics seen.
    """
    b = run["bridge"]["end_of_run"] or run["bridge"]
    n = b["samples"] + b["lost_samples"]
    late = [b[f"rt_late_{t}"] for t in TAILS]
    return {"source": "end_of_run" if run["bridge"]["end_of_run"] else "diagnostics",
            "samples": n, "lost_samples": b["lost_samples"], "lost_fraction": b["lost_samples"] / n,
            "kernel_drops": b["kernel_drops"], "gaps": b["gaps"], "late_commands": late,
            "late_fraction": (max(late) / b["rt_samples"]) if b["rt_samples"] else None,
            "machine_udp_rcvbuf_errors": run["machine_udp_rcvbuf_errors"]}


def main(argv=None) -> int:
    """Run the check (module docstring); prints and writes the figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration-s", type=float, default=30.0, help="rig time of every run (default 30)")
    p.add_argument("--window-s", type=float, default=4.0, help="steady window at the end (default 4)")
    p.add_argument("--rate-hz", type=float, default=2000.0, help="sample rate of the rig (default 2000)")
    p.add_argument("--laws", nargs="+", default=["zero", "cubic_velocity"], help="controller laws to compare")
    p.add_argument("--configs", nargs="+", default=["realtime_controllers"], choices=sorted(CONFIGS),
                   help="OS configurations of the emulator run, each run in turn; ratios against the first "
                   "(default: realtime_controllers, the bring-up's)")
    p.add_argument("--skip-lockstep", action="store_true", help="no lockstep baseline (no amplitude comparison)")
    p.add_argument("--out", default="benchmarks/results/bridge_realtime.json", help="where to write the figures")
    args = p.parse_args(argv)
    if not 0 < args.window_s < args.duration_s - 1.0:
        print("bridge_realtime: --window-s must be > 0 and end more than 1 s after the pluck", file=sys.stderr)
        return 2
    work = pathlib.Path(tempfile.mkdtemp(prefix="bridge_realtime_"))
    program_file = work / "program.yaml"
    write_program(program_file, parametric_resonance_program(AMPLITUDE_G, FREQUENCY_HZ, "right", PLUCK_UE, PLUCK_AT_S))
    calibration = write_calibration(work / "calibration.yaml", args.rate_hz)
    results = {"duration_s": args.duration_s, "window_s": args.window_s, "rate_hz": args.rate_hz,
               "configs": args.configs, "load_average_at_start": os.getloadavg(), "laws": {}}
    for law in args.laws:
        lockstep = (None if args.skip_lockstep else
                    run_lockstep(law, args.duration_s, program_file, args.window_s, args.rate_hz, calibration))
        runs = {}
        for config in args.configs:
            emulator = run_emulator(law, args.duration_s, program_file, args.window_s,
                                    str(work / f"logs_{law}_{config}"), args.rate_hz, calibration, config)
            emulator["loss"] = loss_figures(emulator)
            if lockstep is not None:
                emulator["relative_difference"] = {
                    t: (emulator["amplitude_ue"][t] - lockstep["amplitude_ue"][t]) / lockstep["amplitude_ue"][t]
                    for t in TAILS}
            runs[config] = emulator
            print(f"{law} [{config}]: " + ", ".join(f"{t} {emulator['amplitude_ue'][t]:.3f} ue" for t in TAILS)
                  + ("" if lockstep is None else " (lockstep " + ", ".join(
                      f"{t} {lockstep['amplitude_ue'][t]:.3f} ue, {100 * emulator['relative_difference'][t]:+.2f} %"
                      for t in TAILS) + ")")
                  + f"; loss {emulator['loss']}", flush=True)
        base = runs[args.configs[0]]["loss"]
        ratios = {c: {key: (r["loss"][key] / base[key] if base[key] else None)
                      for key in ("lost_fraction", "late_fraction")} for c, r in runs.items()}
        results["laws"][law] = {"lockstep": lockstep, "emulator": runs, f"ratio_to_{args.configs[0]}": ratios}
        print(f"{law}: against {args.configs[0]}: {ratios}", flush=True)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
