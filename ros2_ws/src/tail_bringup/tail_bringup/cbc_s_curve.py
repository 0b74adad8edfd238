"""A control-based continuation's S-curve from a named preset: trace it, compare it with the model, draw it.

A preset (``config/cbc/<name>.yaml``, shipped in the package's share; ``--list`` names
them) is one traced branch::

    description: right tail, exciter at 8.8 Hz ...
    driver:              # CBCDriverSettings fields; the rig facts (actuator gains, exciter
      excitation: primary  # conversion, eta) come from the plant file unless given here
      frequency_hz: 8.8
      tails: [right, left]
      start_ue: 20.0
      stop_ue: 125.0
      step_ue: 5.0
      initial_forcing_g: 0.6
    sweep:               # optional: the open-loop up/down stepped-amplitude sweep drawn beside it
      start_g: 0.6       # (SweepPlan fields)
      stop_g: 1.6
      step_g: 0.1
      settle_s: 30.0
      measure_s: 2.0
    model_step_ue: 2.0   # optional: grid of the model's full-ODE branch (shooting)

:func:`trace_s_curve` runs the continuation on the simulated rig -- ROS-free
(:func:`tail_analysis.cbc_simulation.simulate_cbc`, which the node graph reproduces
sample for sample) or through the node graph (``graph=True``:
:func:`tail_bringup.cbc.run_cbc`, lockstep, recorded into ``OUTPUT/bag``) -- then traces
the model's branch by shooting on the full ODE (``periodic_orbits``), compares every
accepted point with it (``cbc_comparison.compare``), runs the open-loop sweep and
returns it all; :func:`write_s_curve` writes ``s_curve.png`` and ``points.csv`` and
:func:`summary_lines` the figures the README quotes.

The command: ``ros2 run tail_bringup cbc_s_curve PRESET [--output DIR] [--graph]``
(``tail_bringup.cli.cbc_s_curve``). Choice: a preset is a file per branch, like the
experiment presets (``config/experiments/``); a path to such a file is accepted too.
"""

from __future__ import annotations

import csv
import dataclasses
import pathlib
import time
from typing import Mapping

import numpy as np

from tail_analysis.cbc_comparison import (BranchComparison, SweepPlan, compare, model_case, open_loop_amplitude_sweep,
                                          plot_s_curve)
from tail_analysis.cbc_simulation import simulate_cbc
from tail_analysis.periodic_orbits import orbit_at_amplitude, orbit_guess, trace_amplitude_branch
from tail_common.config import from_mapping
from tail_common.errors import ConfigError
from tail_common.files import load_yaml_file
from tail_common.parameters import TAILS, PlantParameters, tail_index
from tail_common.resources import package_config_path
from tail_controllers.cbc_driver import CBCDriverSettings, rig_facts
from tail_model.rig import RigConfig

__all__ = ["SCurvePreset", "SCurve", "preset_dir", "preset_names", "load_preset", "trace_s_curve", "write_s_curve",
           "summary_lines"]

_KEYS = {"description", "driver", "sweep", "model_step_ue"}


def preset_dir() -> pathlib.Path:
    """The shipped presets' folder (config/cbc/ beside the source or in the installed share)."""
    return package_config_path("tail_bringup", __file__, "cbc/right_8p8hz.yaml").parent


def preset_names() -> list[str]:
    """Names of the shipped presets."""
    return sorted(p.stem for p in preset_dir().glob("*.yaml"))


@dataclasses.dataclass(frozen=True)
class SCurvePreset:
    """One branch to trace: the driver's settings, the sweep drawn beside it, the model's grid."""

    name: str
    description: str
    driver: CBCDriverSettings
    sweep: SweepPlan | None
    model_step_ue: float = 2.0


def load_preset(name: str, plant: PlantParameters) -> SCurvePreset:
    """Preset ``name`` (a shipped preset's name, or a path to a preset file), validated.

    An unknown name raises :class:`ConfigError` naming the shipped presets.
    """
    path = pathlib.Path(name)
    if not (name.endswith((".yaml", ".yml")) or path.is_file()):
        names = preset_names()
        if name not in names:
            raise ConfigError(f"no CBC preset {name!r}; presets: {', '.join(names)} (or a path to a preset file)")
        path = preset_dir() / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"CBC preset file {path} does not exist; give a preset name ({', '.join(preset_names())}) "
                          "or an existing file")
    doc = load_yaml_file(path, "CBC preset")
    where = f"CBC preset {path.stem}"
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{where} must hold a YAML mapping")
    unknown = sorted(set(doc) - _KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]}; accepted: {', '.join(sorted(_KEYS))}")
    if not isinstance(doc.get("driver"), Mapping):
        raise ConfigError(f"{where}: 'driver' must be a mapping of the continuation driver's settings")
    # validated field by field (types, ranges, unknown keys), the rig facts from the plant file unless given
    driver = from_mapping(CBCDriverSettings, {**rig_facts(plant), **doc["driver"]}, where=f"{where}.driver",
                          require_all=False)
    sweep = None
    if doc.get("sweep") is not None:
        sweep = from_mapping(SweepPlan, doc["sweep"], where=f"{where}.sweep", require_all=False)
        if not (0.0 < sweep.start_g < sweep.stop_g and sweep.step_g > 0.0 and sweep.settle_s > 0.0
                and sweep.measure_s > 0.0):
            raise ConfigError(f"{where}.sweep: needs 0 < start_g < stop_g and positive step_g, settle_s, measure_s")
    step = doc.get("model_step_ue", 2.0)
    if not (isinstance(step, (int, float)) and step > 0.0):
        raise ConfigError(f"{where}.model_step_ue = {step!r}; accepted: a number > 0")
    return SCurvePreset(path.stem, str(doc.get("description", "")), driver, sweep, float(step))


@dataclasses.dataclass(frozen=True)
class SCurve:
    """A traced branch: the points (JSON documents, accepted or not), the model comparison, the sweep."""

    preset: SCurvePreset
    points: tuple[dict, ...]
    rig_time_s: float
    wall_s: float
    comparison: BranchComparison | None
    sweep: tuple

    @property
    def accepted(self) -> list[dict]:
        """The accepted points, in order."""
        return [d for d in self.points if d["status"] == "accepted"]


def trace_s_curve(preset: SCurvePreset, plant: PlantParameters, rig: RigConfig, output: pathlib.Path | None = None,
                  *, graph: bool = False, sweep: bool = True) -> SCurve:
    """Trace ``preset`` on the simulated rig ``rig`` and compare it with the model (module docstring).

    ``graph``: through the node graph, recorded into ``output/bag`` (which must not exist).
    """
    settings = preset.driver
    t0 = time.perf_counter()
    if graph:
        from .cbc import run_cbc

        if output is None:
            raise ConfigError("a graph run records a bag: give an output folder")
        bag = output / "bag"
        if bag.exists():
            raise ConfigError(f"{bag} exists; remove it or choose another --output")
        run = run_cbc(settings, bag)
        docs, rig_time_s = tuple(run.points), run.run.rig_time_s
    else:
        run = simulate_cbc(plant, rig, settings)
        if run.fault is not None:
            raise ConfigError(f"the rig faulted during the continuation: {run.fault}")
        docs, rig_time_s = tuple(pt.to_document() for pt in run.points), run.rig_time_s
    wall = time.perf_counter() - t0
    accepted = [d for d in docs if d["status"] == "accepted"]
    comparison = None
    first = tail_index(settings.tails[0])
    if accepted:
        case = model_case(settings.excitation, settings.frequency_hz, settings.exciter_gain, settings.tails[0], rig)
        amps = [d["amplitude_ue"][first] for d in accepted]
        low, high = max(min(amps) - preset.model_step_ue, preset.model_step_ue), max(amps) + preset.model_step_ue
        grid = np.arange(low, high + preset.model_step_ue, preset.model_step_ue)
        start = None
        if settings.excitation == "parametric":
            # no linear orbit to start from: the first accepted point's measured phasors start the shooting
            start = orbit_at_amplitude(plant, case, float(grid[0]), orbit_guess(
                case, accepted[0]["forcing_g"], [complex(*_fundamental(accepted[0], t)) for t in TAILS]))
        branch = trace_amplitude_branch(plant, case, grid, start)
        comparison = compare(plant, branch, amps, [d["forcing_g"] for d in accepted],
                             [d["amplitude_ue"][1 - first] for d in accepted])
    rows = ()
    if sweep and preset.sweep is not None:
        rows = tuple(open_loop_amplitude_sweep(plant, rig, settings.excitation, settings.frequency_hz,
                                               settings.exciter_gain, preset.sweep))
    return SCurve(preset, docs, rig_time_s, wall, comparison, rows)


def _fundamental(doc: Mapping, tail: str) -> list[float]:
    """(re, im) of ``tail``'s response fundamental in the point's last window before its gain check."""
    last = [it for it in doc["iterations"] if it["kind"] != "gain_check"][-1]
    return last["response_ue"][tail][0]


def write_s_curve(curve: SCurve, output: pathlib.Path) -> list[pathlib.Path]:
    """Write ``points.csv`` (every point; the model columns for the accepted ones) and ``s_curve.png``."""
    output.mkdir(parents=True, exist_ok=True)
    settings = curve.preset.driver
    first = tail_index(settings.tails[0])
    compared = dict(zip((d["index"] for d in curve.accepted), curve.comparison.points if curve.comparison else ()))
    with open(output / "points.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "status", "reference_amplitude_ue", "amplitude_ue", "forcing_g", "model_forcing_g",
                    "force_error", "model_amplitude_ue", "amplitude_error", "beyond_fold", "model_stable",
                    "other_amplitude_ue", "model_other_amplitude_ue", "control_fundamental_right",
                    "control_fundamental_left", "gain_check_change", "newton_iterations", "trials", "settle_time_s",
                    "rig_time_s", "reason"])
        for d in curve.points:
            c = compared.get(d["index"])
            model = ([c.model_forcing_g, c.force_error, c.model_amplitude_ue, c.amplitude_error, int(c.beyond_fold),
                      int(c.model_stable), c.other_amplitude_ue, c.model_other_amplitude_ue] if c is not None else
                     ["", "", "", "", "", "", d["amplitude_ue"][1 - first], ""])
            inv = d["fundamental_invasiveness"]
            w.writerow([d["index"], d["status"], d["reference_amplitude_ue"], d["amplitude_ue"][first], d["forcing_g"],
                        *model, inv.get("right", ""), inv.get("left", ""),
                        "" if d["gain_check_change"] is None else d["gain_check_change"], d["newton_iterations"],
                        len(d["iterations"]), d["settle_time_s"], d["rig_time_s"], d["reason"]])
    written = [output / "points.csv"]
    if curve.comparison is not None:
        others = [(d["forcing_g"], d["amplitude_ue"][first], d["status"]) for d in curve.points
                  if d["status"] != "accepted"]
        title = f"{curve.preset.name}: {curve.preset.description} ({len(curve.accepted)} points)"
        written.append(plot_s_curve(output / "s_curve.png", curve.comparison, sweep=curve.sweep, unaccepted=others,
                                    title=title))
    return written


def summary_lines(curve: SCurve) -> list[str]:
    """The figures of a traced branch (README, Control-based continuation)."""
    docs, accepted = curve.points, curve.accepted
    lines = [f"points: {len(accepted)} accepted of {len(docs)}"]
    for d in docs:
        if d["status"] != "accepted":
            lines.append(f"point {d['index']} (A {d['reference_amplitude_ue']:g} ue): {d['status']}: {d['reason']}")
    if not accepted:
        return lines
    comparison = curve.comparison
    unstable = [c for c in comparison.points if not c.model_stable]
    inner = [c for c in unstable if not c.beyond_fold]
    off_fold = [abs(c.amplitude_error) for c in comparison.points if not c.beyond_fold]
    lines += [
        f"{len(unstable)} on the model's unstable branch",
        f"rig time {curve.rig_time_s:.1f} s ({60.0 * len(accepted) / curve.rig_time_s:.2f} points per minute of rig "
        f"time), wall {curve.wall_s:.1f} s",
        f"trials per point: mean {np.mean([len(d['iterations']) for d in accepted]):.1f}, first point "
        f"{len(accepted[0]['iterations'])}; Newton iterations per point: mean "
        f"{np.mean([d['newton_iterations'] for d in accepted]):.1f}, max "
        f"{max(d['newton_iterations'] for d in accepted)}",
        f"worst |force error| {comparison.worst('force_error'):.3%} (unstable branch "
        f"{comparison.worst('force_error', True):.3%}); worst |amplitude error| at the measured force "
        f"{max(off_fold, default=float('nan')):.3%} (unstable branch, off the folds: "
        f"{max((abs(c.amplitude_error) for c in inner), default=float('nan')):.3%}); other tail "
        f"{max(abs(c.other_amplitude_ue / c.model_other_amplitude_ue - 1) for c in comparison.points):.3%}",
        "largest control fundamental / excitation force: "
        f"{max(max(d['fundamental_invasiveness'].values()) for d in accepted):.3%}; largest amplitude change with "
        f"the gains doubled: {max((d['gain_check_change'] or 0.0) for d in accepted):.3%}",
    ]
    for fold in comparison.folds:
        lines.append(f"fold: measured {fold.amplitude_ue:.2f} ue / {fold.forcing_g:.4f} g, model "
                     f"{fold.model_amplitude_ue:.2f} ue / {fold.model_forcing_g:.4f} g ({fold.force_error:+.3%} "
                     "in force)")
    first = tail_index(curve.preset.driver.tails[0])
    for r in curve.sweep:
        lines.append(f"sweep {r.direction:4s} {r.excitation_amplitude_g:.2f} g: "
                     f"{(r.right_amplitude_ue, r.left_amplitude_ue)[first]:7.2f} ue")
    return lines
