"""main_job: the command -- parse the options into a :class:`~tail_bringup.main_job.MainJobSpec`, run, print.

Usage: ``main_job [--output-dir DIR] [--processes] [--amplitude-g 3.0] [--frequency-hz 18.0] ...``
(``main_job --help`` lists every option). Bad options: one line on stderr, exit code 2. Exit code 3: a
lockstep run was invalid, or a closed-loop run through the rig bridge did not keep up with the rig's
rate (:func:`~tail_bringup.realtime_report.closed_loop_verdict`; the summary and files are written first).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from tail_common.config import describe_range
from tail_common.errors import ConfigError, InvalidRunError
from tail_common.parameters import TAILS

from ..main_job import MainJobSpec, run_main_job
from ..main_job_identification import print_identification
from ..neural_comparison import print_neural_comparison
from ..realtime_report import format_realtime

__all__ = ["main"]


def _parse(argv) -> MainJobSpec:
    """The spec the command line asks for (argparse exits with 2 on a malformed option)."""
    p = argparse.ArgumentParser(prog="main_job", description=__import__("tail_bringup.main_job").main_job.__doc__
                                .splitlines()[0])
    for f in dataclasses.fields(MainJobSpec):
        flag = "--" + f.name.replace("_", "-")
        meta = f.metadata
        text = f"{meta['description']} [{describe_range(meta)}; default {f.default!r}]"
        if f.type in ("bool", bool):
            p.add_argument(flag, action="store_true", help=text)
        elif meta.get("choices"):
            p.add_argument(flag, choices=meta["choices"], default=f.default, help=text)
        else:
            kind = {"float": float, "int": int, "str": str}.get(f.type if isinstance(f.type, str) else f.type.__name__)
            p.add_argument(flag, type=kind, default=f.default, help=text)
    args = p.parse_args(argv)
    try:
        return MainJobSpec(**vars(args))
    except ConfigError as err:
        p.error(str(err))


def print_summary(summary: dict, out: str) -> None:
    """The summary as the command prints it."""
    a = summary["steady_amplitude_ue"]
    print(f"parametric resonance, {summary['base_accel_amplitude_g']:g} g at {summary['excitation_frequency_hz']:g} Hz "
          f"({summary['mode']}, {summary['samples']} samples, {summary['rig_time_s']:.1f} s rig time in "
          f"{summary['wall_time_s']:.1f} s wall, real-time factor {summary['real_time_factor']:.2f})")
    print(f"  settled: {'yes' if summary['settled'] else 'NO (max duration reached)'}")
    print(f"  steady amplitude at {summary['response_frequency_hz']:g} Hz: right {a['right']:.1f} ue, "
          f"left {a['left']:.1f} ue")
    print(f"  phase relation: {summary['phase_relation']} (left - right = "
          f"{summary['phase_left_minus_right_deg']:.1f} deg)")
    for line in format_realtime(summary["realtime"]) if summary.get("realtime") else ():
        print(f"  {line}")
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
        for line in format_realtime(closed["realtime"]) if closed.get("realtime") else ():
            print(f"  {line}")
        if closed.get("realtime_invalid"):
            print(f"  NOT VALID: {closed['realtime_invalid']}")
    if summary["fault"]:
        print(f"  fault: {summary['fault']}")
    files = "strain.csv, strain.npz, strain.png, summary.json"
    if closed:
        files += ", closed_loop_strain.csv, closed_loop_strain.npz, comparison.png"
    print(f"  wrote {out}/{files}")
    if summary.get("identification"):
        print_identification(summary["identification"])


def main(argv=None) -> None:
    """Entry point of ``ros2 run tail_bringup main_job``."""
    spec = _parse(sys.argv[1:] if argv is None else argv)
    if hasattr(sys.stdout, "reconfigure"):
        sys.stdout.reconfigure(line_buffering=True)  # (each line as it is printed, also into a file or a pipe)
    try:
        summary = run_main_job(spec)
    except ConfigError as err:
        print(f"main_job: error: {err}", file=sys.stderr)
        raise SystemExit(2)
    except InvalidRunError as err:
        print(f"main_job: error: {err}", file=sys.stderr)
        raise SystemExit(3)
    except KeyboardInterrupt:
        raise SystemExit(130)
    (print_neural_comparison if spec.neural else print_summary)(summary, spec.output_dir)
    invalid = (summary.get("closed_loop") or {}).get("realtime_invalid")
    if invalid:  # (the files are written; the closed loop is not a result: the exit code says so)
        print(f"main_job: error: the closed-loop run through the rig bridge is {invalid}", file=sys.stderr)
        raise SystemExit(3)
    refused = "error" in (summary.get("identification") or {})  # (a bag through the bridge with a gap)
    raise SystemExit(1 if summary["fault"] or refused else 0)


if __name__ == "__main__":
    main()
