"""``run_study STUDY.yaml|PRESET``: run a parameter study on Dask and print its summary (the thin command).

Parses, calls :func:`~tail_identification.study_runner.run_study` (the API), prints and plots::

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

from tail_plant_sim.config import ConfigError
from tail_plant_sim.resources import package_config_path

from .study_runner import read_results, run_study
from .study_spec import StudySpec, load_study
from .study_summary import class_fractions, coverage_table

__all__ = ["main", "presets_dir", "resolve_study", "summarize"]


def presets_dir() -> pathlib.Path:
    """The shipped study presets (config/studies/)."""
    return package_config_path("tail_identification", __file__, "studies/basin_17hz.yaml").parent


def resolve_study(name: str) -> StudySpec:
    """A study file's path, or a preset's name."""
    path = pathlib.Path(name)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return load_study(path)
    preset = presets_dir() / f"{name}.yaml"
    if not preset.is_file():
        names = sorted(p.stem for p in presets_dir().glob("*.yaml"))
        raise ConfigError(f"study {name!r} is neither a file nor a preset; accepted presets: {', '.join(names)}")
    return load_study(preset)


def summarize(spec: StudySpec, out: pathlib.Path) -> list[str]:
    """Lines of the summary, and the plots and CSVs, of a study's results in ``out``."""
    from .study_plots import plot_basin_map, plot_coverage, plot_gain_map

    table, meta = read_results(out)
    n_points = table["point_id"].nunique()
    lines = [f"{spec.name}: {n_points} points" + ("" if meta.get("complete") else
                                                   f" (incomplete: {meta.get('chunks_done')} chunks done)")]
    axes = [a.name for a in spec.design.axes]
    if "attractor_class" in table:
        for kind, share in class_fractions(table).items():
            rows = table[table["attractor_class"] == kind]
            amps = "" if kind in ("escaped", "unsettled") else \
                f"  amplitudes ({rows['right_amplitude_ue'].mean():.4g}, {rows['left_amplitude_ue'].mean():.4g}) ue"
            lines.append(f"  {kind:32s} {100 * share:6.2f} %  ({len(rows)} points){amps}")
        if {"right_strain_ue", "left_strain_ue"} <= set(axes) and spec.design.kind == "grid":
            path = plot_basin_map(table, out / "basins.png", title=f"{spec.name}: {spec.description}")
            lines.append(f"wrote {path}")
    if "right_suppression" in table or "right_peak_voltage_v" in table:
        numeric = [a for a in axes if a not in ("case", "plant")]
        for col in ("right_suppression", "left_suppression", "right_peak_voltage_v", "left_peak_voltage_v",
                    "right_mean_power_w", "left_mean_power_w"):
            if col in table:
                v = table[col]
                lines.append(f"  {col:26s} min {v.min():.4g}  median {v.median():.4g}  max {v.max():.4g}")
        if "within_authority" in table:
            lines.append(f"  within the actuator authority ({spec.run.voltage_limit_v:g} V): "
                         f"{100 * table['within_authority'].mean():.1f} % of the points")
        if len(numeric) == 2 and spec.design.kind == "grid":
            path = plot_gain_map(table, out / "gain_map.png", numeric[0], numeric[1], spec.run.voltage_limit_v,
                                 title=f"{spec.name}: {spec.description}")
            lines.append(f"wrote {path}")
    if "contains" in table:
        cov = coverage_table(table)
        lines.append(f"  {'plant':10s} {'parameter':33s} {'n':>5s} {'coverage':>9s} {'+/- s.e.':>9s} "
                     f"{'Wilson 95 %':>15s} {'mean z':>7s} {'std z':>6s}")
        for _, r in cov.iterrows():
            flag = "" if r["consistent"] else "  OFF"
            lines.append(f"  {r.get('plant', ''):10s} {r['parameter']:33s} {r['n']:5d} {r['coverage']:9.3f} "
                         f"{r['std_error']:9.3f} [{r['wilson_low']:.3f}, {r['wilson_high']:.3f}] "
                         f"{r['mean_z']:7.2f} {r['std_z']:6.2f}{flag}")
        if cov.attrs.get("failed_points"):
            lines.append(f"  {cov.attrs['failed_points']} points could not be identified (status column)")
        cov.to_csv(out / "coverage.csv", index=False)
        path = plot_coverage(cov, out / "coverage.png", title=f"{spec.name}: {spec.description}")
        lines.append(f"wrote {path}, {out / 'coverage.csv'}")
    return lines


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
