"""main_job: a real experiment on the simulated rig, end to end, through the node graph.

Principal parametric resonance (ch. 2): the shaker drives the base at about
3 g near 18 Hz, both tails start at rest and the right tail is plucked
slightly. The run continues until both tails' response at half the excitation
frequency has settled, then the job prints the steady amplitudes and the
phase relation of the tails and writes the strain time series (CSV, NPZ), a
plot (PNG) and a summary (JSON) to the output folder.

Usage: ``main_job [--output-dir DIR] [--processes] [--amplitude-g 3.0] [--frequency-hz 18.0] ...``
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys
import time

import numpy as np
from tail_plant_sim.config import ConfigError
from tail_plant_sim.excitation import ExcitationProgram, PluckEvent, SineStep, write_program
from tail_plant_sim.parameters import TAILS

from .collector import SampleCollector
from .graph import InProcessGraph, ProcessGraph
from .response import dominant_frequency_hz, harmonic_fit, phase_difference_rad, phase_relation, steady_state

__all__ = ["main", "parametric_resonance_program"]

#: Window over which amplitudes are compared for steady state, rig seconds.
STEADY_WINDOW_S = 2.0
#: Relative change of amplitude between consecutive windows that counts as settled.
STEADY_TOLERANCE = 0.005
#: Below this amplitude (ue) a tail counts as at rest (the trivial response).
TRIVIAL_UE = 1.0


def parametric_resonance_program(amplitude_g: float, frequency_hz: float, pluck_tail: str,
                                 pluck_ue: float, pluck_at_s: float) -> ExcitationProgram:
    """Shaker sine until stopped, with one pluck."""
    return ExcitationProgram(output="shaker", steps=(SineStep(amplitude_g, frequency_hz, 0.0, 0.0),),
                             events=(PluckEvent(pluck_at_s, pluck_tail, pluck_ue),))


def _parse(argv) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="main_job", description=__doc__.splitlines()[0])
    p.add_argument("--output-dir", default="out/main_job", help="folder for the time series, plot and summary")
    p.add_argument("--amplitude-g", type=float, default=3.0, help="shaker amplitude, g (default 3.0)")
    p.add_argument("--frequency-hz", type=float, default=18.0, help="shaker frequency, Hz (default 18.0)")
    p.add_argument("--pluck-tail", choices=TAILS, default="right", help="tail plucked at the start")
    p.add_argument("--pluck-ue", type=float, default=5.0, help="pluck release strain, ue (default 5)")
    p.add_argument("--pluck-at-s", type=float, default=0.5, help="pluck time, s (default 0.5)")
    p.add_argument("--min-duration-s", type=float, default=10.0, help="run at least this long, rig s")
    p.add_argument("--max-duration-s", type=float, default=120.0, help="give up settling after this, rig s")
    p.add_argument("--seed", type=int, default=0, help="measurement-noise seed")
    p.add_argument("--processes", action="store_true", help="run each node in its own process")
    p.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default: ROS_DOMAIN_ID)")
    args = p.parse_args(argv)
    if not args.amplitude_g >= 0 or not args.frequency_hz > 0:
        p.error("--amplitude-g must be >= 0 and --frequency-hz > 0")
    if not 0 < args.min_duration_s <= args.max_duration_s:
        p.error("need 0 < --min-duration-s <= --max-duration-s")
    return args


def run(args: argparse.Namespace) -> dict:
    """Run the experiment; returns the summary that is also written to summary.json."""
    out = pathlib.Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    program = parametric_resonance_program(args.amplitude_g, args.frequency_hz, args.pluck_tail,
                                           args.pluck_ue, args.pluck_at_s)
    program_file = out / "excitation_program.yaml"
    write_program(program_file, program)
    plant = {"rig.seed": args.seed, "duration_s": args.max_duration_s}
    generator = {"program_file": str(program_file)}
    controllers = {t: {"law": "zero"} for t in TAILS}
    response_hz = 0.5 * args.frequency_hz  # principal parametric resonance responds at W/2
    wall0 = time.monotonic()

    def settled(collector: SampleCollector) -> bool:
        if collector.latest_ns * 1e-9 < max(args.min_duration_s, 3 * STEADY_WINDOW_S):
            return False
        rec = collector.record()
        return all(
            steady_state(rec.t_s, rec.strain_ue[:, i], response_hz, window_s=STEADY_WINDOW_S,
                         tolerance=STEADY_TOLERANCE, floor=TRIVIAL_UE).settled
            for i in range(2)
        )

    next_check = [0.0]

    def check(collector: SampleCollector) -> bool:
        t = collector.latest_ns * 1e-9
        if t < next_check[0]:
            return False
        next_check[0] = t + STEADY_WINDOW_S
        return settled(collector)

    if args.processes:
        import rclpy
        from tail_plant_sim.ros_io import make_executor

        plant["shutdown_when_done"] = True
        plant["min_strain_subscribers"] = 2  # the controller and this job's collector
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=args.domain_id)
        collector = SampleCollector(context=context)
        executor = make_executor(context)
        executor.add_node(collector)
        env = dict(os.environ)
        if args.domain_id is not None:
            env["ROS_DOMAIN_ID"] = str(args.domain_id)
        try:
            with ProcessGraph(plant, generator, controllers, env=env, log_dir=str(out / "logs")) as graph:
                while not check(collector) and graph.processes["plant_simulator"].poll() is None:
                    executor.spin_once(timeout_sec=0.05)
                record = collector.record()
        finally:
            executor.shutdown()
            collector.destroy_node()
            rclpy.shutdown(context=context)
        fault = None
    else:
        with InProcessGraph(plant, generator, controllers, extra=(lambda c: SampleCollector(context=c),),
                            domain_id=args.domain_id) as graph:
            collector = graph.extra[0]
            graph.spin_until(lambda: check(collector))
            record = collector.record()
            fault = str(graph.plant.fault) if graph.plant.fault else None
    wall_s = time.monotonic() - wall0
    return _report(args, out, record, response_hz, wall_s, fault, settled_flag=_final_settled(record, response_hz))


def _final_settled(record, response_hz: float) -> bool:
    return all(
        steady_state(record.t_s, record.strain_ue[:, i], response_hz, window_s=STEADY_WINDOW_S,
                     tolerance=STEADY_TOLERANCE, floor=TRIVIAL_UE).settled
        for i in range(2)
    )


def _report(args, out: pathlib.Path, record, response_hz: float, wall_s: float, fault, settled_flag: bool) -> dict:
    t = record.t_s
    if len(t) < 100:
        raise RuntimeError("the rig produced fewer than 100 samples; see the node logs")
    last = t > t[-1] - 2.0 * STEADY_WINDOW_S
    fits = {tail: harmonic_fit(t[last], record.strain_ue[last, i], response_hz) for i, tail in enumerate(TAILS)}
    dphi = phase_difference_rad(fits["right"], fits["left"])
    trivial = all(f.amplitude < TRIVIAL_UE for f in fits.values())
    summary = {
        "experiment": "principal parametric resonance",
        "base_accel_amplitude_g": args.amplitude_g,
        "excitation_frequency_hz": args.frequency_hz,
        "response_frequency_hz": response_hz,
        "pluck": {"tail": args.pluck_tail, "strain_ue": args.pluck_ue, "at_s": args.pluck_at_s},
        "settled": settled_flag,
        "rig_time_s": float(t[-1]),
        "samples": int(len(t)),
        "wall_time_s": wall_s,
        "real_time_factor": float(t[-1] / wall_s),
        "steady_amplitude_ue": {tail: f.amplitude for tail, f in fits.items()},
        "dominant_frequency_hz": {tail: dominant_frequency_hz(t[last], record.strain_ue[last, i])
                                  for i, tail in enumerate(TAILS)},
        "phase_left_minus_right_deg": math.degrees(dphi),
        "phase_relation": "trivial (both at rest)" if trivial else phase_relation(dphi),
        "fault": fault,
        "mode": "processes" if args.processes else "in-process",
    }
    data = np.column_stack([t, record.strain_ue, record.base_accel_g])
    np.savetxt(out / "strain.csv", data, delimiter=",", fmt="%.9g",
               header="t_s,right_strain_ue,left_strain_ue,base_accel_g", comments="")
    np.savez_compressed(out / "strain.npz", t_s=t, strain_ue=record.strain_ue, base_accel_g=record.base_accel_g)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _plot(out / "strain.png", t, record.strain_ue, summary)
    return summary


def _plot(path: pathlib.Path, t: np.ndarray, strain: np.ndarray, summary: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 8), constrained_layout=True)
    for ax, i, tail in ((axes[0], 0, "right"), (axes[1], 1, "left")):
        ax.plot(t, strain[:, i], lw=0.4, color="C0" if i == 0 else "C1")
        ax.set_ylabel(f"{tail} tail strain (ue)")
        ax.set_title(f"{tail} tail: steady amplitude {summary['steady_amplitude_ue'][tail]:.1f} ue", fontsize=10)
    axes[1].set_xlabel("time (s)")
    zoom = t > t[-1] - 0.5
    axes[2].plot(t[zoom], strain[zoom, 0], label="right", color="C0")
    axes[2].plot(t[zoom], strain[zoom, 1], label="left", color="C1")
    axes[2].set_xlabel("time (s)")
    axes[2].set_ylabel("strain (ue)")
    axes[2].legend(loc="upper right")
    axes[2].set_title(f"last 0.5 s: {summary['phase_relation']} "
                      f"(left - right = {summary['phase_left_minus_right_deg']:.0f} deg)", fontsize=10)
    fig.suptitle(f"Parametric excitation {summary['base_accel_amplitude_g']:g} g at "
                 f"{summary['excitation_frequency_hz']:g} Hz, pluck {summary['pluck']['strain_ue']:g} ue "
                 f"on the {summary['pluck']['tail']} tail")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _print(summary: dict, out: str) -> None:
    a = summary["steady_amplitude_ue"]
    print(f"parametric resonance, {summary['base_accel_amplitude_g']:g} g at {summary['excitation_frequency_hz']:g} Hz "
          f"({summary['mode']}, {summary['samples']} samples, {summary['rig_time_s']:.1f} s rig time in "
          f"{summary['wall_time_s']:.1f} s wall, real-time factor {summary['real_time_factor']:.2f})")
    print(f"  settled: {'yes' if summary['settled'] else 'NO (max duration reached)'}")
    print(f"  steady amplitude at {summary['response_frequency_hz']:g} Hz: right {a['right']:.1f} ue, "
          f"left {a['left']:.1f} ue")
    print(f"  phase relation: {summary['phase_relation']} (left - right = "
          f"{summary['phase_left_minus_right_deg']:.1f} deg)")
    if summary["fault"]:
        print(f"  fault: {summary['fault']}")
    print(f"  wrote {out}/strain.csv, strain.npz, strain.png, summary.json")


def main(argv=None) -> None:
    """Entry point of ``ros2 run tail_identification main_job``."""
    args = _parse(sys.argv[1:] if argv is None else argv)
    try:
        summary = run(args)
    except ConfigError as err:
        print(f"main_job: error: {err}", file=sys.stderr)
        raise SystemExit(2)
    except KeyboardInterrupt:
        raise SystemExit(130)
    _print(summary, args.output_dir)
    raise SystemExit(1 if summary["fault"] else 0)


if __name__ == "__main__":
    main()

