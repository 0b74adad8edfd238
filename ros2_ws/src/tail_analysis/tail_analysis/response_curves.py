"""Response-curve, census and overlay commands, with the dissertation's figures as presets.

Three console scripts, each taking a preset name from ``config/response_presets.yaml``
(or ``--presets FILE``):

* ``response_curves PRESET [--theory-only] [--sweeps] [--modulated]``: continuation of every curve
  of the preset (e.g. ``fig3_2``: the parametric frequency response for increasing cubic-feedback
  gains) -- the first-order theory and the full ODE (harmonic balance with Floquet stability,
  :mod:`~tail_analysis.ode_continuation`) on one plot, with the continuation window and
  the branches it cuts stated on it -- written as ``PRESET.csv`` (first order, one row per point:
  curve, branch, parameter, amplitude of every tail and absorber, stability, unstable
  eigenvalues), ``PRESET_bifurcations.csv`` (folds, branch points with criticality, Hopf points),
  ``PRESET.npz``, ``PRESET.png``, ``PRESET_ode.csv`` / ``PRESET_ode_bifurcations.csv`` (the full
  ODE's curves with peaks and largest Floquet exponent; its bifurcations and the trivial
  solution's Floquet boundaries) and ``PRESET_discrepancy.csv`` (per first-order branch, the
  largest difference from the ODE, printed too). ``--sweeps`` adds the preset's simulated up/down
  sweeps to the plot (``PRESET_sweep.csv``; minutes), ``--modulated`` the amplitude envelopes of
  the modulated responses born at the first-order Hopf points (``PRESET_modulated.csv``).
* ``attractor_census PRESET``: the census at one (F, Omega): attractors with basin fractions
  and amplitudes (``PRESET_attractors.csv``, printed), the per-initial-condition labels
  (``PRESET_census.npz``) and the basin map of the (u1, u2) slice (``PRESET_basins.png``);
  ``--sweep`` runs the preset's up/down sweeps instead (``PRESET_sweep.csv``).
* ``response_overlay PRESET``: continuation curves seeded by the census, with the census
  attractors and the up/down sweeps of the full ODE drawn on top (``PRESET_overlay.png``) and
  the theory-against-simulation table (``PRESET_comparison.csv``: every simulated steady
  response, the nearest stable theoretical branch at the same parameter and the relative
  difference).

Bad input -- an unknown preset or case, a start that does not converge, an empty parameter
range, a range without any solution -- ends with one line on stderr and exit code 2, and
nothing is written.
"""

from __future__ import annotations

import csv
import dataclasses
import pathlib
from typing import Any, Mapping, Sequence

import numpy as np

from tail_common.config import from_mapping, load_document
from tail_common.errors import ConfigError, ConvergenceError
from tail_common.resources import package_config_path

from .census import SimulationSettings, census, initial_grid, initial_random, sweep
from .continuation import ContinuationSettings, Diagram, trace_diagram
from .equilibria import solve_equilibrium
from .harmonic_balance import HarmonicBalanceSettings
from .modulated_responses import ModulatedSettings, continue_from_hopf
from .modulation import PARAMETERS, CaseConfig, ModulationSystem
from .ode_continuation import OdeSettings, theory_discrepancy, trace_ode_diagram

__all__ = ["Preset", "load_presets", "default_presets_path", "run_curves", "run_ode_curves", "run_census",
           "run_sweeps", "run_overlay", "run_modulated", "write_diagrams", "write_ode_outputs", "window_summary",
           "compare"]


def default_presets_path() -> pathlib.Path:
    """The shipped presets: config/response_presets.yaml beside the source or in the installed share."""
    return package_config_path("tail_analysis", __file__, "response_presets.yaml")


@dataclasses.dataclass(frozen=True)
class Preset:
    """One figure: a case, the continued parameter and its range, and the curves drawn."""

    name: str
    description: str
    parameter: str
    parameter_range: tuple[float, float]
    curves: tuple                  # ((label, CaseConfig), ...)
    continuation: ContinuationSettings
    simulation: SimulationSettings
    start: tuple | None            # (parameter value, x) that must converge, or None
    census_points: tuple           # parameter values of the census (overlay) / the census preset's own point
    sweep_values: tuple            # up-sweep steps (overlay, --sweep)
    grid: Mapping[str, Any]        # basin-map slice
    random_initial: int
    ode: OdeSettings = OdeSettings()                                    # full-ODE diagram (response_curves)
    harmonic_balance: HarmonicBalanceSettings = HarmonicBalanceSettings()


_PRESET_KEYS = {"description", "case", "parameter", "range", "base", "curves", "continuation", "simulation", "start",
                "census_points", "sweep", "grid", "random_initial", "ode", "harmonic_balance"}


def _preset(name: str, data: Mapping[str, Any]) -> Preset:
    where = f"preset {name}"
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where} must be a mapping")
    unknown = sorted(set(data) - _PRESET_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]}; accepted: {', '.join(sorted(_PRESET_KEYS))}")
    parameter = data.get("parameter", "frequency_hz")
    if parameter not in PARAMETERS:
        raise ConfigError(f"{where}: parameter {parameter!r} is unknown; accepted: {', '.join(PARAMETERS)}")
    rng = data.get("range")
    if not (isinstance(rng, (list, tuple)) and len(rng) == 2 and all(isinstance(v, (int, float)) for v in rng)):
        raise ConfigError(f"{where}: range must be [low, high], got {rng!r}")
    lo, hi = float(rng[0]), float(rng[1])
    if not lo < hi:
        raise ConfigError(f"{where}: range [{lo:g}, {hi:g}] is empty; accepted: low < high")
    base = dict(data.get("base", {}))
    base.setdefault("case", data.get("case"))
    base.setdefault(parameter, lo)
    curves = []
    for i, override in enumerate(data.get("curves") or [{}]):
        override = dict(override)
        label = str(override.pop("label", f"({chr(97 + i)})"))
        fields = {**base, **override}
        curves.append((label, from_mapping(CaseConfig, fields, where=f"{where}.curves[{i}]", require_all=False)))
    start = None
    if data.get("start") is not None:
        s = data["start"]
        if not (isinstance(s, Mapping) and set(s) == {"value", "x"}):
            raise ConfigError(f"{where}: start must be {{value: number, x: [p1, q1, ...]}}")
        start = (float(s["value"]), np.asarray(s["x"], dtype=float))
    sweep_cfg = data.get("sweep")
    sweep_values: tuple = ()
    if sweep_cfg is not None:
        if not (isinstance(sweep_cfg, Mapping) and set(sweep_cfg) == {"from", "to", "step"}):
            raise ConfigError(f"{where}: sweep must be {{from: number, to: number, step: number}}")
        a, b, step = (float(sweep_cfg[k]) for k in ("from", "to", "step"))
        if not (step > 0 and b > a):
            raise ConfigError(f"{where}: sweep needs from < to and step > 0")
        sweep_values = tuple(np.round(np.arange(a, b + 0.5 * step, step), 10))
    return Preset(
        name=name, description=str(data.get("description", "")), parameter=parameter, parameter_range=(lo, hi),
        curves=tuple(curves),
        continuation=from_mapping(ContinuationSettings, data.get("continuation", {}), where=f"{where}.continuation",
                                  require_all=False),
        simulation=from_mapping(SimulationSettings, data.get("simulation", {}), where=f"{where}.simulation",
                                require_all=False),
        start=start, census_points=tuple(float(v) for v in data.get("census_points", ())), sweep_values=sweep_values,
        grid=dict(data.get("grid", {"right_ue": [-200.0, 200.0], "left_ue": [-600.0, 600.0], "points": [24, 24]})),
        random_initial=int(data.get("random_initial", 0)),
        ode=from_mapping(OdeSettings, data.get("ode", {}), where=f"{where}.ode", require_all=False),
        harmonic_balance=from_mapping(HarmonicBalanceSettings, data.get("harmonic_balance", {}),
                                      where=f"{where}.harmonic_balance", require_all=False))


def load_presets(path: str | pathlib.Path | None = None) -> dict[str, Preset]:
    """All presets of a file, validated (a bad one raises ConfigError naming it)."""
    path = pathlib.Path(path) if path is not None else default_presets_path()
    doc = load_document(path)
    if not isinstance(doc.get("presets"), Mapping):
        raise ConfigError(f"{path} must hold a mapping 'presets: {{name: ...}}'")
    try:
        return {name: _preset(name, data) for name, data in doc["presets"].items()}
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def _get(presets: Mapping[str, Preset], name: str) -> Preset:
    if name not in presets:
        raise ConfigError(f"preset {name!r} is unknown; accepted: {', '.join(sorted(presets))}")
    return presets[name]


# -- computations (the api layer) -------------------------------------------------------------------
def run_curves(plant, preset: Preset, seeds: Sequence = ()) -> list[Diagram]:
    """One diagram per curve of the preset. Raises ConvergenceError/ConfigError on bad input."""
    diagrams = []
    for label, case in preset.curves:
        system = ModulationSystem(plant, case)
        extra = list(seeds)
        if preset.start is not None:
            value, x = preset.start
            start_system = system.at(preset.parameter, value)
            if x.shape != (system.dimension,):
                raise ConfigError(f"preset {preset.name}: start x must have {system.dimension} components "
                                  f"(p, q per oscillator of {case.case}), got {x.size}")
            eq = solve_equilibrium(start_system, x)
            extra.insert(0, (value, eq.x))
        d = trace_diagram(system, preset.parameter, preset.parameter_range, preset.continuation, seeds=extra)
        if not any(len(b.parameter) > 1 for b in d.branches):
            raise ConvergenceError(f"preset {preset.name} {label}: no solution branch in "
                                   f"{preset.parameter} = [{preset.parameter_range[0]:g}, "
                                   f"{preset.parameter_range[1]:g}]")
        diagrams.append(d)
    return diagrams


def run_ode_curves(plant, preset: Preset, theory: Sequence[Diagram]) -> list[Diagram]:
    """The full ODE's diagram of every curve of the preset (harmonic balance + Floquet), seeded by ``theory``."""
    return [trace_ode_diagram(plant, case, preset.parameter, preset.parameter_range, preset.continuation,
                              preset.harmonic_balance, preset.ode, theory=th)
            for (_, case), th in zip(preset.curves, theory)]


def run_census(plant, preset: Preset, case: CaseConfig | None = None, value: float | None = None):
    """Census of the preset's first curve at ``value`` (default: its first census point)."""
    case = case or preset.curves[0][1]
    if value is None:
        if not preset.census_points:
            raise ConfigError(f"preset {preset.name} has no census_points")
        value = preset.census_points[0]
    case = case.with_parameter(preset.parameter, value)
    g = preset.grid
    try:
        n1, n2 = (int(v) for v in g["points"])
        grid = initial_grid(tuple(g["right_ue"]), tuple(g["left_ue"]), n1, n2)
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"preset {preset.name}: grid must be {{right_ue: [lo, hi], left_ue: [lo, hi], "
                          "points: [n_right, n_left]}") from None
    states = np.vstack([grid, initial_random(plant, preset.random_initial, seed=preset.continuation.seed,
                                             fraction_of_edge=0.4)]) if preset.random_initial else grid
    return census(plant, case, states, preset.simulation), (n1, n2)


def run_sweeps(plant, preset: Preset):
    """Up and down sweeps of every curve of the preset over its sweep steps."""
    if not preset.sweep_values:
        raise ConfigError(f"preset {preset.name} has no sweep")
    cases = [case for _, case in preset.curves]
    return sweep(plant, cases, preset.parameter, preset.sweep_values, preset.simulation)


def compare(diagram: Diagram, value: float, amplitudes_ue: np.ndarray) -> tuple[float, np.ndarray]:
    """Relative difference of a simulated response to the nearest stable theoretical state at ``value``.

    Returns (max relative difference over the tails, theoretical amplitudes); (inf, NaN) when
    the theory has no stable state there.
    """
    states = diagram.stable_states_at(value)
    n_t = len(diagram.system.tails)
    best, best_amp = np.inf, np.full(len(diagram.labels), np.nan)
    for _, amp, _ in states:
        rel = float(np.max(np.abs(amp[:n_t] - amplitudes_ue[:n_t]) / np.maximum(amp[:n_t], 1.0)))
        if rel < best:
            best, best_amp = rel, amp
    return best, best_amp


def run_overlay(plant, preset: Preset):
    """Census at every census point (seeds), continuation, and sweeps of the preset's first curve."""
    label, case = preset.curves[0]
    censuses = [run_census(plant, preset, case, v)[0] for v in preset.census_points]
    seeds = [(c.case.parameter(preset.parameter), a.x) for c in censuses for a in c.attractors
             if a.dissertation_type]
    single = dataclasses.replace(preset, curves=((label, case),))
    diagram = run_curves(plant, single, seeds=seeds)[0]
    sweeps = sweep(plant, [case], preset.parameter, preset.sweep_values, preset.simulation) \
        if preset.sweep_values else None
    return diagram, censuses, sweeps


# -- outputs -------------------------------------------------------------------------------------------
def window_summary(diagrams: Sequence[Diagram]) -> str:
    """One line for the plot: the continuation window and how many branches it cuts."""
    d = diagrams[0]
    lo, hi = d.parameter_range
    cut = sum(1 for dd in diagrams for b in dd.branches
              if np.abs(b.x).max() > 0.0 and any(sp.kind == "range_end" for sp in b.special))
    unit = {"frequency_hz": "Hz", "amplitude_g": "g", "gain": ""}[d.parameter_name]
    ends = "every nontrivial branch closes or leaves the well inside it" if cut == 0 else \
        f"{cut} nontrivial branch(es) end at its edge"
    return f"continuation window {lo:g}-{hi:g} {unit}: {ends}"


def run_modulated(diagrams: Sequence[Diagram], settings: ModulatedSettings = ModulatedSettings(max_points=20)):
    """Per diagram, the families of modulated responses from its distinct Hopf points.

    Symmetric images once; also the lines reporting the ones that could not be started.
    """
    families, notes = [], []
    for d in diagrams:
        seen, mine = [], []
        for h in d.bifurcations("hopf"):
            if any(abs(h.parameter - v) < 1e-6 and np.allclose(h.amplitudes_ue, a, atol=1e-6) for v, a in seen):
                continue
            seen.append((h.parameter, h.amplitudes_ue))
            try:
                mine.append(continue_from_hopf(d, h, settings))
            except (ConvergenceError, np.linalg.LinAlgError) as err:
                notes.append(f"  modulated responses from the Hopf point at {d.parameter_name} = {h.parameter:.6g}: "
                             f"not started ({err})")
        families.append(mine)
    return families, notes


def write_diagrams(diagrams: Sequence[Diagram], labels: Sequence[str], out: pathlib.Path, name: str,
                   title: str = "", ode: Sequence[Diagram] | None = None, sweeps=None,
                   modulated: Sequence | None = None) -> list[pathlib.Path]:
    """CSV, bifurcation CSV, NPZ and PNG of the (first-order) diagrams.

    The plot also draws the full ODE's diagrams ``ode``, simulated ``sweeps`` and the modulated responses'
    envelopes ``modulated`` when given (these last also in ``NAME_modulated.csv``).
    """
    from .plots import plot_diagrams

    out.mkdir(parents=True, exist_ok=True)
    names = diagrams[0].labels
    par = diagrams[0].parameter_name
    rows, brows = [], []
    arrays: dict[str, list] = {k: [] for k in ("curve", "branch", "parameter", "stable", "n_unstable")}
    arrays["amplitudes_ue"] = []
    for ci, (d, lab) in enumerate(zip(diagrams, labels)):
        for b in d.branches:
            for k in range(len(b.parameter)):
                rows.append([lab, b.id, f"{b.parameter[k]:.10g}", *(f"{a:.8g}" for a in b.amplitudes_ue[k]),
                             int(b.stable[k]), int(b.n_unstable[k])])
            arrays["curve"] += [ci] * len(b.parameter)
            arrays["branch"] += [b.id] * len(b.parameter)
            arrays["parameter"] += list(b.parameter)
            arrays["stable"] += list(b.stable)
            arrays["n_unstable"] += list(b.n_unstable)
            arrays["amplitudes_ue"] += list(b.amplitudes_ue)
        for sp in d.bifurcations():
            brows.append([lab, sp.branch, sp.kind, sp.criticality, sp.local_criticality, f"{sp.parameter:.10g}",
                          *(f"{a:.8g}" for a in sp.amplitudes_ue)])
    paths = [out / f"{name}.csv", out / f"{name}_bifurcations.csv", out / f"{name}.npz", out / f"{name}.png"]
    amp_cols = [f"{n}_amplitude_ue" for n in names]
    with open(paths[0], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["curve", "branch", par, *amp_cols, "stable", "n_unstable"])
        w.writerows(rows)
    with open(paths[1], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["curve", "branch", "kind", "criticality", "local_criticality", par, *amp_cols])
        w.writerows(brows)
    np.savez(paths[2], parameter_name=par, curve_labels=np.array(list(labels)), oscillators=np.array(names),
             **{k: np.array(v) for k, v in arrays.items()})
    note = window_summary(list(diagrams) + list(ode or []))
    plot_diagrams(diagrams, labels, paths[3], title=title, ode=ode, sweeps=sweeps, note=note, modulated=modulated)
    if modulated is not None:
        paths.append(out / f"{name}_modulated.csv")
        with open(paths[-1], "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["curve", "hopf_" + par, par, "period_s", "stable",
                        *(f"{n}_envelope_min_ue" for n in names), *(f"{n}_envelope_max_ue" for n in names)])
            for fams, lab in zip(modulated, labels):
                for f in fams:
                    for k in range(len(f.parameter)):
                        w.writerow([lab, f"{f.hopf.parameter:.8g}", f"{f.parameter[k]:.8g}", f"{f.period_s[k]:.6g}",
                                    int(f.stable[k]), *(f"{v:.6g}" for v in f.envelope_min_ue[k]),
                                    *(f"{v:.6g}" for v in f.envelope_max_ue[k])])
    return paths


def write_ode_outputs(theory: Sequence[Diagram], ode: Sequence[Diagram], labels: Sequence[str], out: pathlib.Path,
                      name: str) -> tuple[list[pathlib.Path], dict]:
    """Write the full ODE's curves, bifurcations and the theory-against-ODE table.

    ``NAME_ode.csv`` (curves), ``NAME_ode_bifurcations.csv`` (bifurcations and trivial-solution boundaries)
    and ``NAME_discrepancy.csv`` (per first-order branch). Returns (paths, {label: [BranchDiscrepancy, ...]}).
    """
    out.mkdir(parents=True, exist_ok=True)
    names = ode[0].labels
    par = ode[0].parameter_name
    amp_cols = [f"{n}_amplitude_ue" for n in names]
    paths = [out / f"{name}_ode.csv", out / f"{name}_ode_bifurcations.csv", out / f"{name}_discrepancy.csv"]
    with open(paths[0], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["curve", "branch", par, *amp_cols, *(f"{n}_peak_ue" for n in names), "stable", "n_unstable",
                    "largest_floquet_exponent_per_s"])
        for d, lab in zip(ode, labels):
            for b in d.branches:
                for k in range(len(b.parameter)):
                    w.writerow([lab, b.id, f"{b.parameter[k]:.10g}", *(f"{a:.8g}" for a in b.amplitudes_ue[k]),
                                *(f"{a:.8g}" for a in d.system.peak_ue(b.x[k])), int(b.stable[k]),
                                int(b.n_unstable[k]), f"{b.eigenvalues[k].real.max():.6g}"])
    with open(paths[1], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["curve", "branch", "kind", "criticality", "local_criticality", par, *amp_cols])
        for d, lab in zip(ode, labels):
            for sp in d.bifurcations():
                w.writerow([lab, sp.branch, sp.kind, sp.criticality, sp.local_criticality, f"{sp.parameter:.10g}",
                            *(f"{a:.8g}" for a in sp.amplitudes_ue)])
            for tb in d.trivial_boundaries:
                w.writerow([lab, 0, f"trivial_{tb.kind}", "unstable above" if tb.unstable_above else "unstable below",
                            "", f"{tb.parameter:.10g}", *(["0"] * len(names))])
    tables = {}
    with open(paths[2], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["curve", "theory_branch", "points", "matched", "stable_matched", "max_relative_difference",
                    f"at_{par}", "max_relative_difference_stable", f"stable_at_{par}",
                    "max_relative_difference_stable_above_20_percent_of_peak", "stable_without_stable_counterpart"])
        for th, d, lab in zip(theory, ode, labels):
            rows = theory_discrepancy(th, d)
            tables[lab] = rows
            for r in rows:
                w.writerow([lab, r.branch, r.points, r.matched, r.stable_matched, f"{r.max_relative:.6g}",
                            f"{r.at_parameter:.8g}", f"{r.max_relative_stable:.6g}", f"{r.at_parameter_stable:.8g}",
                            f"{r.max_relative_stable_large:.6g}", r.stable_without_stable_counterpart])
    return paths, tables


def _write_census(result, shape, out: pathlib.Path, name: str) -> list[pathlib.Path]:
    from .plots import plot_basin_map

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}_attractors.csv", out / f"{name}_census.npz", out / f"{name}_basins.png"]
    m = len(result.attractors[0].amplitudes_ue) if result.attractors else 2
    labels = ["right", "left", "right_absorber", "left_absorber"][:m]
    with open(paths[0], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["attractor", "kind", "dissertation_type", "basin_fraction", "count",
                    *(f"{n}_amplitude_ue" for n in labels), "phase_difference_deg"])
        for i, a in enumerate(result.attractors):
            w.writerow([i, a.kind, a.dissertation_type, f"{a.basin_fraction:.4f}", a.count,
                        *(f"{v:.5g}" for v in a.amplitudes_ue), f"{np.degrees(a.phase_difference_rad):.1f}"])
    np.savez(paths[1], initial_states=result.initial_states, attractor_of=result.attractor_of,
             duration_s=result.duration_s, kinds=np.array([a.kind for a in result.attractors]),
             amplitudes_ue=np.array([a.amplitudes_ue for a in result.attractors]))
    plot_basin_map(result, shape, paths[2])
    return paths


def _write_sweeps(result, out: pathlib.Path, name: str) -> pathlib.Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}_sweep.csv"
    m = result.amplitudes_ue.shape[1]
    labels = ["right", "left", "right_absorber", "left_absorber"][:m]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["sweep", "direction", result.parameter_name, *(f"{n}_amplitude_ue" for n in labels),
                    "phase_difference_deg", "settled", "escaped"])
        for k in range(len(result.parameter)):
            w.writerow([result.sweep_id[k], result.direction[k], f"{result.parameter[k]:.6g}",
                        *(f"{v:.5g}" for v in result.amplitudes_ue[k]),
                        f"{np.degrees(result.phase_difference_rad[k]):.1f}", int(result.settled[k]),
                        int(result.escaped[k])])
    return path
