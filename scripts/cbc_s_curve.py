"""Trace the right tail's full S-curve by control-based continuation and overlay it on the model and a sweep.

The primary-resonance case of issue 14 (``PRIMARY_S_CURVE``: exciter on the right tail at 8.8 Hz,
both tails on the ``cbc`` law, reference amplitude 20 .. 125 ue in 5 ue steps) on the simulated rig
with its measurement noise, the ROS-free lockstep run (:func:`tail_analysis.cbc_simulation.simulate_cbc`,
which the node graph reproduces sample for sample: ``tail_bringup/test/test_cbc_graph.py``; ``--graph``
runs it through the graph instead, about five times slower). Then

* the model's branch by shooting on the full ODE (``periodic_orbits``, 2 ue grid, folds by Brent),
* every point against it (``cbc_comparison.compare``: force error at the measured amplitude,
  amplitude error at the measured force on the same piece of the branch, model stability),
* the measured folds against the model's,
* an up/down stepped-amplitude sweep of the open-loop rig (0.6 .. 1.6 g, 0.1 g steps, 30 s settle,
  2 s measurement) with its jumps,

and writes ``OUTPUT/s_curve.png``, ``OUTPUT/points.csv`` and prints the figures the README quotes.

Usage: ``source scripts/env.sh && python scripts/cbc_s_curve.py [--output out/cbc] [--graph]``
(about 3 minutes ROS-free on a quiet 2-core machine).
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import time

import numpy as np

from tail_analysis.cbc_comparison import SweepPlan, compare, model_case, open_loop_amplitude_sweep, plot_s_curve
from tail_analysis.cbc_simulation import simulate_cbc
from tail_analysis.periodic_orbits import trace_amplitude_branch
from tail_common.parameters import load_plant_parameters
from tail_controllers.cbc_driver import PRIMARY_S_CURVE, default_driver_settings
from tail_model.rig import load_rig_config


def _points_from_graph(settings, output: pathlib.Path) -> tuple[list[dict], float]:
    from tail_bringup.cbc import run_cbc

    bag = output / "bag"
    if bag.exists():
        raise SystemExit(f"cbc_s_curve: {bag} exists; remove it or choose another --output")
    run = run_cbc(settings, bag)
    return list(run.points), run.run.rig_time_s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--output", default="out/cbc")
    p.add_argument("--graph", action="store_true", help="run through the node graph (recorded into OUTPUT/bag)")
    args = p.parse_args()
    output = pathlib.Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    plant, rig = load_plant_parameters(), load_rig_config(None)
    settings = default_driver_settings(plant, **PRIMARY_S_CURVE)

    t0 = time.perf_counter()
    if args.graph:
        docs, rig_time_s = _points_from_graph(settings, output)
    else:
        run = simulate_cbc(plant, rig, settings)
        if run.fault is not None:
            raise SystemExit(f"cbc_s_curve: the rig faulted: {run.fault}")
        docs, rig_time_s = [pt.to_document() for pt in run.points], run.rig_time_s
    wall_cbc = time.perf_counter() - t0
    accepted = [d for d in docs if d["status"] == "accepted"]
    others = [(d["forcing_g"], d["amplitude_ue"][0], d["status"]) for d in docs if d["status"] != "accepted"]

    case = model_case(settings.excitation, settings.frequency_hz, settings.exciter_gain, "right", rig)
    low = min(d["amplitude_ue"][0] for d in accepted) - 2.0
    high = max(d["amplitude_ue"][0] for d in accepted) + 2.0
    branch = trace_amplitude_branch(plant, case, np.arange(low, high + 2.0, 2.0))
    comparison = compare(plant, branch, [d["amplitude_ue"][0] for d in accepted], [d["forcing_g"] for d in accepted],
                         [d["amplitude_ue"][1] for d in accepted])
    sweep = open_loop_amplitude_sweep(plant, rig, settings.excitation, settings.frequency_hz, settings.exciter_gain,
                                      SweepPlan(0.6, 1.6, 0.1, settle_s=30.0, measure_s=2.0))

    with open(output / "points.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "status", "amplitude_ue", "forcing_g", "model_forcing_g", "force_error",
                    "model_amplitude_ue", "amplitude_error", "beyond_fold", "model_stable", "left_amplitude_ue",
                    "model_left_amplitude_ue", "control_fundamental_right", "control_fundamental_left",
                    "gain_check_change", "newton_iterations", "trials", "settle_time_s", "rig_time_s"])
        for d, c in zip(accepted, comparison.points):
            w.writerow([d["index"], d["status"], c.amplitude_ue, c.forcing_g, c.model_forcing_g, c.force_error,
                        c.model_amplitude_ue, c.amplitude_error, int(c.beyond_fold), int(c.model_stable),
                        c.other_amplitude_ue, c.model_other_amplitude_ue, d["fundamental_invasiveness"]["right"],
                        d["fundamental_invasiveness"]["left"], d["gain_check_change"], d["newton_iterations"],
                        len(d["iterations"]), d["settle_time_s"], d["rig_time_s"]])
    title = (f"right tail, exciter at {settings.frequency_hz:g} Hz: control-based continuation on the simulated rig "
             f"(noise on), {len(accepted)} points")
    plot_s_curve(output / "s_curve.png", comparison, sweep=sweep, unaccepted=others, title=title)

    unstable = [c for c in comparison.points if not c.model_stable]
    inner = [c for c in unstable if not c.beyond_fold]
    print(f"points: {len(accepted)} accepted of {len(docs)}; {len(unstable)} on the model's unstable branch")
    print(f"rig time {rig_time_s:.1f} s ({60.0 * len(accepted) / rig_time_s:.2f} points per minute of rig time), "
          f"wall {wall_cbc:.1f} s")
    print(f"trials per point: mean {np.mean([len(d['iterations']) for d in accepted]):.1f}, first point "
          f"{len(accepted[0]['iterations'])}; Newton iterations per point: mean "
          f"{np.mean([d['newton_iterations'] for d in accepted]):.1f}, max "
          f"{max(d['newton_iterations'] for d in accepted)}")
    print(f"worst |force error| {comparison.worst('force_error'):.3%} (unstable branch "
          f"{comparison.worst('force_error', True):.3%}); worst |amplitude error| at the measured force "
          f"{max(abs(c.amplitude_error) for c in comparison.points if not c.beyond_fold):.3%} "
          f"(unstable branch, off the folds: {max(abs(c.amplitude_error) for c in inner):.3%}); "
          f"left tail {max(abs(c.other_amplitude_ue / c.model_other_amplitude_ue - 1) for c in comparison.points):.3%}")
    print("largest control fundamental / excitation force: "
          f"{max(max(d['fundamental_invasiveness'].values()) for d in accepted):.3%}; "
          f"largest amplitude change with the gains doubled: {max(d['gain_check_change'] for d in accepted):.3%}")
    for fold in comparison.folds:
        print(f"fold: measured {fold.amplitude_ue:.2f} ue / {fold.forcing_g:.4f} g, model {fold.model_amplitude_ue:.2f}"
              f" ue / {fold.model_forcing_g:.4f} g ({fold.force_error:+.3%} in force)")
    for r in sweep:
        print(f"sweep {r.direction:4s} {r.excitation_amplitude_g:.2f} g: right {r.right_amplitude_ue:7.2f} ue")
    print(f"wrote {output / 's_curve.png'} and {output / 'points.csv'}")


if __name__ == "__main__":
    main()
