"""response_curves, attractor_census, response_overlay: the commands over :mod:`tail_analysis.response_curves`."""

from __future__ import annotations

import argparse
import csv
import pathlib
import sys

from tail_common.errors import ConfigError, ConvergenceError
from tail_common.files import check_output_dir
from tail_common.parameters import load_plant_parameters

from ..response_curves import (
    _get,
    _write_census,
    _write_sweeps,
    compare,
    load_presets,
    run_census,
    run_curves,
    run_modulated,
    run_ode_curves,
    run_overlay,
    run_sweeps,
    write_diagrams,
    write_ode_outputs,
)

__all__ = ["main_curves", "main_census", "main_overlay"]

# -- command lines -------------------------------------------------------------------------------------


def _parser(prog: str, doc: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=doc)
    p.add_argument("preset", nargs="?", help="preset name (see --list)")
    p.add_argument("--presets", default=None, help="preset file (default: the shipped response_presets.yaml)")
    p.add_argument("--plant", default=None, help="plant parameter file (default: the identified parameters)")
    p.add_argument("--output-dir", default="out/response_curves", help="folder for the outputs")
    p.add_argument("--list", action="store_true", help="list the presets and exit")
    return p


def _run(prog: str, doc: str, argv, body, extra=None) -> int:
    p = _parser(prog, doc)
    if extra:
        extra(p)
    args = p.parse_args(argv)
    try:
        presets = load_presets(args.presets)
        if args.list:
            for name, pr in presets.items():
                print(f"{name:14s} {pr.curves[0][1].case:20s} {pr.description}")
            return 0
        if not args.preset:
            raise ConfigError("no preset given; run with --list to see them")
        preset = _get(presets, args.preset)
        plant = load_plant_parameters(args.plant)
        check_output_dir(args.output_dir, "output directory (--output-dir)")
        for line in body(plant, preset, pathlib.Path(args.output_dir), args):
            print(line)
    except (ConfigError, ConvergenceError) as err:
        print(f"{prog}: {err}", file=sys.stderr)
        return 2
    return 0


def _bifurcation_lines(d, parameter: str):
    for sp in d.bifurcations():
        crit = f" ({sp.criticality})" if sp.criticality else ""
        amps = ", ".join(f"{a:.4g}" for a in sp.amplitudes_ue)
        yield f"  {sp.kind}{crit} at {parameter} = {sp.parameter:.6g}: amplitudes ({amps}) ue"


def _curves_body(plant, preset, out, args):
    diagrams = run_curves(plant, preset)
    labels = [lab for lab, _ in preset.curves]
    ode = None if args.theory_only else run_ode_curves(plant, preset, diagrams)
    sweeps = run_sweeps(plant, preset) if args.sweeps else None
    modulated, notes = run_modulated(diagrams) if args.modulated else (None, [])
    paths = write_diagrams(diagrams, labels, out, preset.name, title=preset.description, ode=ode, sweeps=sweeps,
                           modulated=modulated)
    tables: dict = {}
    if ode is not None:
        ode_paths, tables = write_ode_outputs(diagrams, ode, labels, out, preset.name)
        paths += ode_paths
    if sweeps is not None:
        paths.append(_write_sweeps(sweeps, out, preset.name))
    for i, (d, lab) in enumerate(zip(diagrams, labels)):
        yield f"{preset.name} {lab}: first order, {len(d.branches)} branches"
        yield from _bifurcation_lines(d, preset.parameter)
        for f in (modulated[i] if modulated is not None else ()):
            yield (f"  modulated responses from the Hopf point at {preset.parameter} = {f.hopf.parameter:.6g}: "
                   f"{len(f.parameter)} orbits over {f.parameter.min():.5g}-{f.parameter.max():.5g}, period "
                   f"{f.period_s.min():.3g}-{f.period_s.max():.3g} s, right tail between "
                   f"{f.envelope_min_ue[:, 0].min():.3g} and {f.envelope_max_ue[:, 0].max():.3g} ue, "
                   f"{int(f.stable.sum())} stable; ended: {f.end}")
        if ode is None:
            continue
        yield f"{preset.name} {lab}: full ODE, {len(ode[i].branches)} branches"
        yield from _bifurcation_lines(ode[i], preset.parameter)
        for tb in ode[i].trivial_boundaries:
            yield (f"  trivial solution, {tb.kind.replace('_', ' ')} at {preset.parameter} = {tb.parameter:.6g} "
                   f"(|mu| = 1; unstable {'above' if tb.unstable_above else 'below'})")
        for r in tables[lab]:
            stable = (f"{100 * r.max_relative_stable:.2f} % on its stable part (at {r.at_parameter_stable:.5g}; "
                      f"{100 * r.max_relative_stable_large:.2f} % where above 20 % of its peak)" if r.stable_matched
                      else "no stable part")
            if r.stable_without_stable_counterpart:
                stable += (f"; at {r.stable_without_stable_counterpart} of its {r.stable_matched} stable points the "
                           "ODE's nearest response is unstable (no stable counterpart)")
            yield (f"  first order vs ODE, branch {r.branch}: largest difference {100 * r.max_relative:.2f} % "
                   f"(at {preset.parameter} = {r.at_parameter:.5g}), {stable}; {r.matched}/{r.points} points matched")
    yield from notes
    yield "wrote " + ", ".join(str(p) for p in paths)


def _census_body(plant, preset, out, args):
    if args.sweep:
        result = run_sweeps(plant, preset)
        path = _write_sweeps(result, out, preset.name)
        for k in range(len(result.parameter)):
            amps = ", ".join(f"{a:.4g}" for a in result.amplitudes_ue[k])
            yield (f"{result.direction[k]:4s} {preset.parameter} = {result.parameter[k]:.4g}: ({amps}) ue"
                   + (" escaped" if result.escaped[k] else ""))
        yield f"wrote {path}"
        return
    result, shape = run_census(plant, preset, value=args.at)
    paths = _write_census(result, shape, out, preset.name)
    case = result.case
    yield (f"{preset.name}: {case.case} at {case.amplitude_g:g} g, {case.frequency_hz:g} Hz, "
           f"{len(result.initial_states)} initial conditions")
    for a in result.attractors:
        amps = ", ".join(f"{v:.4g}" for v in a.amplitudes_ue)
        yield f"  {a.kind:32s} basin {100 * a.basin_fraction:5.1f} %  amplitudes ({amps}) ue"
    found = sorted({a.dissertation_type for a in result.attractors if a.dissertation_type})
    yield f"  dissertation's five responses present: {len(found)} ({', '.join(found)})"
    yield "wrote " + ", ".join(str(p) for p in paths)


def _overlay_body(plant, preset, out, args):
    from ..plots import plot_overlay

    diagram, censuses, sweeps = run_overlay(plant, preset)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for c in censuses:
        value = c.case.parameter(preset.parameter)
        for a in c.attractors:
            if a.dissertation_type:
                rel, theory = compare(diagram, value, a.amplitudes_ue)
                rows.append(["census", value, a.kind, *a.amplitudes_ue[:2], *theory[:2], rel])
    if sweeps is not None:
        for k in range(len(sweeps.parameter)):
            if not sweeps.escaped[k]:
                rel, theory = compare(diagram, sweeps.parameter[k], sweeps.amplitudes_ue[k])
                rows.append([f"sweep {sweeps.direction[k]}", sweeps.parameter[k], "", *sweeps.amplitudes_ue[k, :2],
                             *theory[:2], rel])
    comparison = out / f"{preset.name}_comparison.csv"
    with open(comparison, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["source", preset.parameter, "kind", "ode_right_ue", "ode_left_ue", "theory_right_ue",
                    "theory_left_ue", "relative_difference"])
        w.writerows(rows)
    png = plot_overlay(diagram, out / f"{preset.name}_overlay.png", sweeps=sweeps, census=censuses,
                       title=preset.description)
    for r in rows:
        yield (f"  {r[0]:10s} {preset.parameter} = {r[1]:.4g}: ODE ({r[3]:.4g}, {r[4]:.4g}) ue, theory "
               f"({r[5]:.4g}, {r[6]:.4g}) ue, difference {100 * r[7]:.1f} %")
    yield f"wrote {comparison}, {png}"


def main_curves(argv=None) -> int:
    """``response_curves PRESET [--theory-only] [--sweeps] [--modulated]``: first-order and full-ODE curves.

    Bifurcations, CSV/NPZ/PNG and the theory-against-ODE table; ``--sweeps`` adds the preset's simulated up/down
    sweeps, ``--modulated`` the modulated responses from the first-order Hopf points.
    """

    def extra(p):
        p.add_argument("--theory-only", action="store_true",
                       help="first-order curves only (no harmonic-balance continuation of the full ODE)")
        p.add_argument("--sweeps", action="store_true",
                       help="also run the preset's up/down sweeps of the full ODE and draw them (minutes)")
        p.add_argument("--modulated", action="store_true",
                       help="also continue the modulated responses from every Hopf point of the first-order curves "
                            "and draw their amplitude envelopes (about a second per orbit)")

    return _run("response_curves", "Response curves and bifurcations of a preset: first order (multiple scales), "
                "the full ODE (harmonic balance, Floquet) and optionally simulated sweeps.", argv, _curves_body, extra)


def main_census(argv=None) -> int:
    """``attractor_census PRESET [--at VALUE] [--sweep]``: coexisting responses of the full ODE."""

    def extra(p):
        p.add_argument("--at", type=float, default=None, help="parameter value of the census (default: the preset's)")
        p.add_argument("--sweep", action="store_true", help="run the preset's up/down sweeps instead")

    return _run("attractor_census", "Attractor census (basins) or up/down sweeps of the full ODE.", argv,
                _census_body, extra)


def main_overlay(argv=None) -> int:
    """``response_overlay PRESET``: theory against direct simulation in one picture."""
    return _run("response_overlay", "Continuation curves with census and sweep results of the full ODE.", argv,
                _overlay_body)


if __name__ == "__main__":
    sys.exit(main_curves())
