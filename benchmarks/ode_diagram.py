"""The full ODE's frequency-response diagram (harmonic balance + Floquet) against the first-order one, same run.

Both for preset ``fig2_12`` (parametric, 3.2 g, open loop, 5-21 Hz):

* first order: ``response_curves``' modulation-equation continuation (every branch, stability, folds,
  pitchforks, multi-start seeds) -- the baseline;
* full ODE: :func:`tail_analysis.ode_continuation.trace_ode_diagram` seeded by that diagram --
  every branch of periodic responses of the plant ODE, Floquet stability at every point, folds, branch
  points, Neimark-Sacker points, and the trivial solution's instability boundaries (Floquet scan).

Each is run ``--repeats`` times, interleaved; wall and CPU (process) time, medians.

Usage: ``source scripts/env.sh && python benchmarks/ode_diagram.py [--repeats 3] [--preset fig2_12]``
"""

from __future__ import annotations

import argparse
import statistics
import time

from tail_analysis.ode_continuation import trace_ode_diagram
from tail_analysis.response_curves import load_presets, run_curves
from tail_common.parameters import load_plant_parameters


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--preset", default="fig2_12")
    args = p.parse_args()
    plant = load_plant_parameters()
    preset = load_presets()[args.preset]
    label, case = preset.curves[0]
    first, ode = {"wall": [], "cpu": []}, {"wall": [], "cpu": []}
    for _ in range(args.repeats):
        (theory,), wall, cpu = _timed(lambda: run_curves(plant, preset))
        first["wall"].append(wall)
        first["cpu"].append(cpu)
        full, wall, cpu = _timed(lambda: trace_ode_diagram(plant, case, preset.parameter, preset.parameter_range,
                                                            preset.continuation, preset.harmonic_balance, preset.ode,
                                                            theory=theory))
        ode["wall"].append(wall)
        ode["cpu"].append(cpu)
    med = {k: {q: statistics.median(v[q]) for q in v} for k, v in (("first", first), ("ode", ode))}
    lo, hi = preset.parameter_range
    print(f"{preset.description}; window {lo:g}-{hi:g} Hz; medians of {args.repeats} interleaved runs")
    print("| diagram | what it gives | wall (s) | CPU (s) | ratio (CPU) | runs (wall) |")
    print("|---|---|---|---|---|---|")
    points = sum(len(b.parameter) for b in theory.branches)
    print(f"| first order (baseline) | {len(theory.branches)} branches, {points} points, "
          f"{len(theory.bifurcations())} bifurcations | {med['first']['wall']:.2f} | {med['first']['cpu']:.2f} | 1 | "
          + ", ".join(f"{v:.2f}" for v in first["wall"]) + " |")
    points = sum(len(b.parameter) for b in full.branches)
    print(f"| full ODE, H = {full.system.harmonics}, N = {full.system.settings.samples} | {len(full.branches)} branches, "
          f"{points} points (Floquet at each), {len(full.bifurcations())} bifurcations, "
          f"{len(full.trivial_boundaries)} trivial-solution boundaries | {med['ode']['wall']:.2f} | "
          f"{med['ode']['cpu']:.2f} | {med['ode']['cpu'] / med['first']['cpu']:.1f} | "
          + ", ".join(f"{v:.2f}" for v in ode["wall"]) + " |")


if __name__ == "__main__":
    main()
