"""A study's presets and its report: which study a name means, and the summary, tables and plots of its results."""

from __future__ import annotations

import pathlib

from tail_common.errors import ConfigError
from tail_common.resources import package_config_path

from .runner import read_results
from .spec import StudySpec, load_study
from .summary import class_fractions, coverage_table

__all__ = ["presets_dir", "resolve_study", "summarize"]


def presets_dir() -> pathlib.Path:
    """The shipped study presets (config/studies/)."""
    return package_config_path("tail_studies", __file__, "studies/basin_17hz.yaml").parent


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
    from .plots import plot_basin_map, plot_coverage, plot_gain_map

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
