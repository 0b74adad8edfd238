"""run_experiment: the command -- check an experiment file or preset, run it into a bag, print the summary.

See :mod:`tail_bringup.experiment` for the file format; ``--check`` only
checks the file (everything the run checks) and prints its plan.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import time

from tail_common.errors import BagError, ConfigError, InvalidRunError
from tail_common.parameters import TAILS
from tail_common.segments import OPEN_END

from ..experiment import Experiment, _read_document, load_experiment, preset_names, preset_path, run

__all__ = ["main"]


class _ProgressBar:
    """Progress bar with ETA on a stream: redrawn in place on a terminal, a line every 10 % otherwise."""

    def __init__(self, experiment: Experiment, stream=sys.stderr, width: int = 30):
        self.total_s = experiment.duration_s
        self.stream = stream
        self.width = width
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.wall0 = time.monotonic()
        self.last_decile = -1
        self.labels = []
        for seg in experiment.program.segments():
            if seg.step is None or seg.step.kind == "end":
                break
            self.labels.append((seg.start_ns * 1e-9, f"step {seg.step.index + 1}/{seg.step.count} {seg.step.label} "
                                                     f"({seg.step.stage})"))
            if seg.end_ns == OPEN_END:
                break

    def label(self, t_s: float) -> str:
        current = ""
        for start, text in self.labels:
            if start > t_s:
                break
            current = text
        return current

    def __call__(self, t_s: float) -> None:
        fraction = min(1.0, t_s / self.total_s) if self.total_s > 0 else 1.0
        wall = time.monotonic() - self.wall0
        eta = wall * (1.0 - fraction) / fraction if fraction > 0 else math.inf
        filled = int(round(fraction * self.width))
        text = (f"[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f}%  rig {t_s:7.1f}/"
                f"{self.total_s:.1f} s  {self.label(t_s)}  ETA {eta:.0f} s" if math.isfinite(eta) else
                f"[{'.' * self.width}]   0.0%  starting")
        if self.tty:
            self.stream.write("\r" + text[:160].ljust(160))
            if fraction >= 1.0:
                self.stream.write("\n")
        elif int(fraction * 10) > self.last_decile:
            self.last_decile = int(fraction * 10)
            self.stream.write(text + "\n")
        self.stream.flush()


def _plan(experiment: Experiment) -> str:
    p = experiment.program
    events = {}
    for e in p.events:
        events[e.kind] = events.get(e.kind, 0) + 1
    return (f"{experiment.name}: {experiment.description}\n  {p.step_count()} steps, {p.output} output, "
            f"{experiment.duration_s:g} s of rig time; events: "
            + (", ".join(f"{n} {k}" for k, n in sorted(events.items())) or "none")
            + "\n  controllers: " + ", ".join(f"{t} {experiment.controllers.get(t) or 'none'}" for t in TAILS))


def _parse(argv) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="run_experiment", description=__doc__.splitlines()[0])
    p.add_argument("experiment", nargs="?", help="experiment file, or the name of a preset (see --list)")
    p.add_argument("--bag", help="bag to create (default bags/<name>)")
    p.add_argument("--output-dir", default="out/experiments", help="summary folder's parent (default out/experiments)")
    p.add_argument("--processes", action="store_true", help="run each node in its own process")
    p.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default: ROS_DOMAIN_ID)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="change the experiment document before it is checked (repeatable)")
    p.add_argument("--check", action="store_true", help="only check the experiment and print its plan")
    p.add_argument("--list", action="store_true", help="list the presets")
    args = p.parse_args(argv)
    if not args.list and not args.experiment:
        p.error("give an experiment file or preset name (or --list)")
    return args


def main(argv=None) -> None:
    """Entry point of ``ros2 run tail_bringup run_experiment``."""
    args = _parse(sys.argv[1:] if argv is None else argv)
    if args.list:
        for name in preset_names():
            doc = _read_document(str(preset_path(name)))
            print(f"{name}: {doc.get('experiment', doc).get('description', '')}")
        return
    try:
        experiment = load_experiment(args.experiment, tuple(args.set))
        if args.check:
            print(_plan(experiment))
            return
        bag = pathlib.Path(args.bag or f"bags/{experiment.name}")
        output = pathlib.Path(args.output_dir) / experiment.name
        print(_plan(experiment), flush=True)
        summary = run(experiment, bag, output, processes=args.processes, domain_id=args.domain_id,
                      progress=_ProgressBar(experiment))
    except (ConfigError, BagError) as err:
        print(f"run_experiment: error: {err}", file=sys.stderr)
        raise SystemExit(2)
    except InvalidRunError as err:
        print(f"run_experiment: error: {err}", file=sys.stderr)
        raise SystemExit(3)
    except KeyboardInterrupt:
        raise SystemExit(130)
    print(f"{experiment.name}: {summary['samples']} samples, {summary['rig_time_s']:.1f} s rig time in "
          f"{summary['wall_time_s']:.1f} s wall; {len(summary['steps'])} steps summarised")
    if summary["fault"]:
        print(f"  fault: {summary['fault']}")
    print(f"  bag {bag}; summary {output}/summary.csv, response_curve.png, summary.json")
    raise SystemExit(1 if summary["fault"] else 0)


if __name__ == "__main__":
    main()
