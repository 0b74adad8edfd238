"""main_job: a real experiment on the simulated rig, end to end, through the node graph.

Principal parametric resonance (ch. 2): the shaker drives the base at about
3 g near 18 Hz, both tails start at rest and the right tail is plucked
slightly. The run continues until both tails' response at half the excitation
frequency has settled, then the job prints the steady amplitudes and the
phase relation of the tails and writes the strain time series (CSV, NPZ), a
plot (PNG) and a summary (JSON) to the output folder.

Then the same experiment runs again with cubic velocity feedback on both
tails (ch. 3; gain ``--cubic-gain-s-per-ue2``, the controllers' calibrated
default): the job reports the closed loop's steady amplitudes, the reduction
against the open loop, each PZT's peak voltage and mean power (mean |P| of
P = V C dV/dt over the steady window: a capacitor's plain mean power is ~0),
writes ``closed_loop_strain.csv`` / ``.npz`` (strain and the commanded
voltages) and plots both runs in ``comparison.png``. ``--open-loop-only``
skips it.

Every run is recorded as a rosbag2 bag (MCAP) under ``--bag-dir`` (default
``bags/``, one bag per run, with the full parameter set of every node), and
the report is built from the bags read back with
:func:`~tail_identification.bag_reader.read_bag`.

Usage: ``main_job [--output-dir DIR] [--processes] [--amplitude-g 3.0] [--frequency-hz 18.0] ...``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import sys
import time

import numpy as np
from tail_controllers.power import instantaneous_power_w
from tail_controllers.settings import NEURAL_REFERENCES, CubicVelocitySettings, PowerSettings
from tail_plant_sim.config import ConfigError
from tail_plant_sim.excitation import ExcitationProgram, PluckEvent, SineStep, write_program
from tail_plant_sim.parameters import TAILS

from .bag_reader import read_bag
from .collector import RigRecord, SampleCollector
from .main_job_identification import add_arguments as add_identification_arguments
from .main_job_identification import print_identification, run_identification
from .neural_comparison import print_neural_comparison, run_neural_comparison
from .recorded_run import record_run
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
    p.add_argument("--bag-dir", default="bags", help="folder the runs are recorded into (one bag per run)")
    p.add_argument("--amplitude-g", type=float, default=3.0, help="shaker amplitude, g (default 3.0)")
    p.add_argument("--frequency-hz", type=float, default=18.0, help="shaker frequency, Hz (default 18.0)")
    p.add_argument("--pluck-tail", choices=TAILS, default="right", help="tail plucked at the start")
    p.add_argument("--pluck-ue", type=float, default=5.0, help="pluck release strain, ue (default 5)")
    p.add_argument("--pluck-at-s", type=float, default=0.5, help="pluck time, s (default 0.5)")
    p.add_argument("--min-duration-s", type=float, default=10.0, help="run at least this long, rig s")
    p.add_argument("--max-duration-s", type=float, default=120.0, help="give up settling after this, rig s")
    p.add_argument("--seed", type=int, default=0, help="measurement-noise seed")
    p.add_argument("--processes", action="store_true", help="run each node in its own process")
    p.add_argument("--cubic-gain-s-per-ue2", type=float, default=CubicVelocitySettings().gain_s_per_ue2,
                   help="cubic velocity feedback gain G of the closed-loop run, s/ue^2 (force -G u'^3)")
    p.add_argument("--open-loop-only", action="store_true", help="skip the closed-loop run")
    add_identification_arguments(p)
    p.add_argument("--neural", action="store_true", help="instead: open loop, cubic feedback and the neurocontroller "
                   "at 1 kHz, each --min-duration-s long (tail_identification.neural_comparison)")
    p.add_argument("--neural-reference", choices=NEURAL_REFERENCES, default="zero",
                   help="reference model of the neurocontroller in --neural (default zero)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default: ROS_DOMAIN_ID)")
    args = p.parse_args(argv)
    if not args.amplitude_g >= 0 or not args.frequency_hz > 0:
        p.error("--amplitude-g must be >= 0 and --frequency-hz > 0")
    if not 0 < args.min_duration_s <= args.max_duration_s:
        p.error("need 0 < --min-duration-s <= --max-duration-s")
    if not (math.isfinite(args.cubic_gain_s_per_ue2) and args.cubic_gain_s_per_ue2 >= 0):
        p.error("--cubic-gain-s-per-ue2 must be a finite number >= 0")
    return args


def run(args: argparse.Namespace) -> dict:
    """Run the experiment open loop, then closed loop; returns the summary also written to summary.json."""
    out = pathlib.Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    program = parametric_resonance_program(args.amplitude_g, args.frequency_hz, args.pluck_tail,
                                           args.pluck_ue, args.pluck_at_s)
    program_file = out / "excitation_program.yaml"
    write_program(program_file, program)
    if args.neural:
        return run_neural_comparison(args, program_file)
    response_hz = 0.5 * args.frequency_hz  # principal parametric resonance responds at W/2
    record, fault, wall_s, bag = _run_graph(args, out, program_file, {t: {"law": "zero"} for t in TAILS},
                                            response_hz, "logs", "open_loop")
    summary = _report(args, out, record, response_hz, wall_s, fault, settled_flag=_final_settled(record, response_hz))
    summary["bag"] = str(bag)
    if not args.open_loop_only and not fault:
        cubic = {"law": "cubic_velocity", "cubic_velocity.gain_s_per_ue2": args.cubic_gain_s_per_ue2}
        closed, closed_fault, closed_wall, closed_bag = _run_graph(args, out, program_file, {t: cubic for t in TAILS},
                                                                   response_hz, "logs_closed_loop", "cubic_feedback")
        summary["closed_loop"] = _closed_loop_report(args, out, summary, record, closed, response_hz, closed_wall,
                                                     closed_fault)
        summary["closed_loop"]["bag"] = str(closed_bag)
        summary["fault"] = summary["fault"] or closed_fault
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if not args.skip_identification and not summary["fault"]:
        summary["identification"] = run_identification(args, out)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _run_graph(args: argparse.Namespace, out: pathlib.Path, program_file: pathlib.Path, controllers: dict,
               response_hz: float, log_folder: str, run_name: str):
    """One run through the node graph, recorded into a bag under ``--bag-dir``, until both tails settle.

    Returns (record read back from the bag, fault or None, wall s, bag path).
    """
    plant = {"rig.seed": args.seed, "duration_s": args.max_duration_s}
    generator = {"program_file": str(program_file)}
    wall0 = time.monotonic()

    def settled(collector: SampleCollector) -> bool:
        if collector.latest_ns * 1e-9 < max(args.min_duration_s, 3 * STEADY_WINDOW_S):
            return False
        return _final_settled(collector.record(), response_hz)

    next_check = [0.0]

    def check(collector: SampleCollector) -> bool:
        t = collector.latest_ns * 1e-9
        if t < next_check[0]:
            return False
        next_check[0] = t + STEADY_WINDOW_S
        return settled(collector)

    bag_path = pathlib.Path(args.bag_dir) / f"main_job_{run_name}_{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"
    run = record_run(bag_path, plant, generator, controllers, duration_s=args.max_duration_s,
                     processes=args.processes, domain_id=args.domain_id, collect=True, stop=check,
                     log_dir=out / log_folder)
    # The report is built from the bag, not from the live collector: what was recorded is what is reported.
    record = _without_commands_in_flight(read_bag(bag_path))
    return record, run.fault, run.wall_s, bag_path


def _without_commands_in_flight(record: RigRecord) -> RigRecord:
    """The record without its last samples whose commands had not arrived when it was taken."""
    answered = ~np.isnan(record.voltage_v).any(axis=1)
    n = len(answered) - int(np.argmax(answered[::-1])) if answered.any() else 0
    return RigRecord(*(getattr(record, f.name)[:n] for f in dataclasses.fields(RigRecord)))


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


def _closed_loop_report(args, out: pathlib.Path, summary: dict, open_record, record, response_hz: float,
                        wall_s: float, fault) -> dict:
    """Steady amplitudes, reduction, peak voltage and mean power of the closed-loop run; writes its files."""
    t = record.t_s
    if len(t) < 100:
        raise RuntimeError("the closed-loop rig produced fewer than 100 samples; see the node logs")
    last = t > t[-1] - 2.0 * STEADY_WINDOW_S
    capacitance = PowerSettings().capacitance_f
    steady = {}
    voltage, power = {}, {}
    for i, tail in enumerate(TAILS):
        steady[tail] = harmonic_fit(t[last], record.strain_ue[last, i], response_hz).amplitude
        v = record.voltage_v[:, i]
        answered = ~np.isnan(v)  # in --processes mode a collector may miss a command
        voltage[tail] = float(np.max(np.abs(v[answered]))) if answered.any() else math.nan
        p = instantaneous_power_w(t, np.where(answered, v, 0.0), capacitance)
        both = answered & np.concatenate([[False], answered[:-1]]) & last
        power[tail] = float(np.mean(np.abs(p[both]))) if both.any() else math.nan
    open_amplitude = summary["steady_amplitude_ue"]
    closed = {
        "law": "cubic_velocity",
        "cubic_gain_s_per_ue2": args.cubic_gain_s_per_ue2,
        "settled": _final_settled(record, response_hz),
        "rig_time_s": float(t[-1]),
        "samples": int(len(t)),
        "wall_time_s": wall_s,
        "steady_amplitude_ue": steady,
        "reduction_percent": {tail: 100.0 * (1.0 - steady[tail] / open_amplitude[tail]) for tail in TAILS},
        "peak_voltage_v": voltage,
        "mean_power_w": power,
        "pzt_capacitance_f": capacitance,
        "fault": fault,
    }
    np.savetxt(out / "closed_loop_strain.csv", np.column_stack([t, record.strain_ue, record.base_accel_g,
                                                                record.voltage_v]),
               delimiter=",", fmt="%.9g", comments="",
               header="t_s,right_strain_ue,left_strain_ue,base_accel_g,right_voltage_v,left_voltage_v")
    np.savez_compressed(out / "closed_loop_strain.npz", t_s=t, strain_ue=record.strain_ue,
                        base_accel_g=record.base_accel_g, voltage_v=record.voltage_v)
    _plot_comparison(out / "comparison.png", open_record, record, summary, closed)
    return closed


def _plot_comparison(path: pathlib.Path, open_record, closed_record, summary: dict, closed: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), constrained_layout=True)
    for ax, i, tail in ((axes[0], 0, "right"), (axes[1], 1, "left")):
        ax.plot(open_record.t_s, open_record.strain_ue[:, i], lw=0.4, color="0.6", label="open loop")
        ax.plot(closed_record.t_s, closed_record.strain_ue[:, i], lw=0.4, color="C0" if i == 0 else "C1",
                label="cubic velocity feedback")
        ax.set_ylabel(f"{tail} tail strain (ue)")
        ax.set_title(f"{tail} tail: {summary['steady_amplitude_ue'][tail]:.1f} ue open loop, "
                     f"{closed['steady_amplitude_ue'][tail]:.1f} ue closed loop "
                     f"({closed['reduction_percent'][tail]:.1f} % less)", fontsize=10)
        ax.legend(loc="upper right")
    axes[1].set_xlabel("time (s)")
    for i, tail in enumerate(TAILS):
        axes[2].plot(closed_record.t_s, closed_record.voltage_v[:, i], lw=0.4, label=f"{tail} PZT",
                     color="C0" if i == 0 else "C1")
    axes[2].set_xlabel("time (s)")
    axes[2].set_ylabel("PZT voltage (V)")
    axes[2].set_title("closed-loop commands: peak " + ", ".join(
        f"{tail} {closed['peak_voltage_v'][tail]:.1f} V" for tail in TAILS) + "; mean |P| " + ", ".join(
        f"{tail} {1e3 * closed['mean_power_w'][tail]:.3f} mW" for tail in TAILS), fontsize=10)
    axes[2].legend(loc="upper right")
    fig.suptitle(f"Parametric excitation {summary['base_accel_amplitude_g']:g} g at "
                 f"{summary['excitation_frequency_hz']:g} Hz: open loop and cubic velocity feedback "
                 f"(G = {closed['cubic_gain_s_per_ue2']:g} s/ue^2) on both tails")
    fig.savefig(path, dpi=110)
    plt.close(fig)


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
    closed = summary.get("closed_loop")
    if closed:
        c = closed["steady_amplitude_ue"]
        print(f"cubic velocity feedback on both tails, G = {closed['cubic_gain_s_per_ue2']:g} s/ue^2 "
              f"({closed['samples']} samples, {closed['rig_time_s']:.1f} s rig time in "
              f"{closed['wall_time_s']:.1f} s wall)")
        print(f"  settled: {'yes' if closed['settled'] else 'NO (max duration reached)'}")
        print(f"  steady amplitude at {summary['response_frequency_hz']:g} Hz: right {c['right']:.1f} ue, "
              f"left {c['left']:.1f} ue")
        print("  reduction: " + ", ".join(f"{t} {closed['reduction_percent'][t]:.1f} %" for t in TAILS))
        print("  peak voltage: " + ", ".join(f"{t} {closed['peak_voltage_v'][t]:.1f} V" for t in TAILS))
        print("  mean power (mean |V C dV/dt|, steady state): "
              + ", ".join(f"{t} {1e3 * closed['mean_power_w'][t]:.3f} mW" for t in TAILS))
    if summary["fault"]:
        print(f"  fault: {summary['fault']}")
    files = "strain.csv, strain.npz, strain.png, summary.json"
    if closed:
        files += ", closed_loop_strain.csv, closed_loop_strain.npz, comparison.png"
    print(f"  wrote {out}/{files}")
    if summary.get("identification"):
        print_identification(summary["identification"])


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
    (print_neural_comparison if args.neural else _print)(summary, args.output_dir)
    raise SystemExit(1 if summary["fault"] else 0)


if __name__ == "__main__":
    main()

