"""``run_study STUDY.yaml|PRESET``: run a parameter study on Dask and print its summary (the thin command).

Parses, calls :func:`~tail_studies.runner.run_study` (the API), prints and plots::

    run_study basin_17hz                         # a shipped preset (config/studies/, --list)
    run_study my_study.yaml --workers 2          # an embedded LocalCluster of 2 worker processes
    run_study my_study.yaml --scheduler tcp://head:8786   # an existing Dask cluster, nothing else changes
    run_study coverage --time-budget-s 3600      # stop submitting after an hour; rerun to resume

Writes ``OUTPUT_DIR/<study name>/``: ``results.parquet`` (the tidy table with the study, versions and
seeds in its metadata), ``manifest.json``, ``chunks/`` (one file per finished chunk: what resuming
reuses), ``summary.txt`` (what is printed) and the plots the measures allow (``basins.png``,
``gain_map.png``, ``coverage.png``, ``coverage.csv``). A bad study file, an unknown preset or an
unreachable scheduler give one line on stderr and exit code 2; failed chunks (reported as they
happen) give exit code 1 after the rest of the study has completed.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from tail_common.errors import ConfigError

from ..report import presets_dir, resolve_study, summarize
from ..runner import run_study
from ..spec import load_study

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="run_study", description="Run a parameter study (grid or random design) on Dask.")
    p.add_argument("study", nargs="?", help="study file (YAML) or preset name (see --list)")
    p.add_argument("--output-dir", default="out/studies", help="parent folder; the study writes OUTPUT_DIR/<name>/")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: an embedded "
                   "LocalCluster)")
    p.add_argument("--workers", type=int, default=None, help="worker processes of the embedded cluster "
                                                             "(default: the machine's cores)")
    p.add_argument("--time-budget-s", type=float, default=None,
                   help="stop submitting chunks after this wall time; rerun the same command to resume")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.add_argument("--list", action="store_true", help="list the presets and exit")
    return p


def main(argv=None) -> int:
    """The ``run_study`` command."""
    args = _parser().parse_args(argv)
    try:
        if args.list:
            for path in sorted(presets_dir().glob("*.yaml")):
                spec = load_study(path)
                print(f"{path.stem:24s} {spec.description}")
            return 0
        if not args.study:
            raise ConfigError("no study given; pass a study file or a preset name (--list shows them)")
        if args.workers is not None and args.workers < 1:
            raise ConfigError(f"--workers = {args.workers}; accepted: >= 1")
        if args.time_budget_s is not None and not args.time_budget_s > 0:
            raise ConfigError(f"--time-budget-s = {args.time_budget_s:g}; accepted: > 0")
        spec = resolve_study(args.study)
        out = pathlib.Path(args.output_dir) / spec.name
        result = run_study(spec, out, scheduler=args.scheduler, workers=args.workers,
                           progress=not args.no_progress, time_budget_s=args.time_budget_s)
        lines = [f"{spec.name}: {result.n_chunks} chunks ({result.computed_chunks} computed, {result.reused_chunks} "
                 f"reused, {len(result.failed_chunks)} failed) in {result.wall_s:.1f} s"]
        if result.results_path is not None:
            lines += summarize(spec, out)
            lines.append(f"wrote {result.results_path}")
        for i, f in result.failed_chunks.items():
            lines.append(f"FAILED chunk {i}: {f['where']}: {f['error']}")
        if not result.complete and not result.failed_chunks:
            lines.append("incomplete: rerun the same command to compute the remaining chunks")
        (out / "summary.txt").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
        return 1 if result.failed_chunks else 0
    except ConfigError as err:
        print(f"run_study: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("run_study: interrupted; finished chunks are kept, rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
