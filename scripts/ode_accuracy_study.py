"""Full-ODE continuation against long-time integration of the same ODE, every case: backs the README's table.

For each case below, the full ODE's diagram (harmonic balance + Floquet, seeded by the first-order one)
is traced, and on every stable run of every branch ``per_stable_run`` points are integrated (both ends of
the run -- the stable points nearest the bifurcations, by bisection between continuation points, at which the
perturbation still decays within the integration time and that are at least 1 mHz from the bifurcation -- and
ones evenly spaced in arclength between, so a short run gets as many as a long one), plus the most unstable
point of every unstable run
(:mod:`tail_analysis.ode_validation`). Each starts on the periodic solution with a 0.2 % seeded
perturbation; a stable point must come back within 0.5 % in amplitude, an unstable one must leave.

Usage: ``source scripts/env.sh && python scripts/ode_accuracy_study.py [--csv out/ode_accuracy.csv]`` (about
a quarter of an hour on a quiet 2-core machine).
"""

from __future__ import annotations

import argparse
import collections
import csv
import pathlib
import time

import numpy as np

from tail_analysis.continuation import trace_diagram
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_analysis.ode_continuation import trace_ode_diagram
from tail_analysis.ode_validation import ValidationSettings, check_points, integrate_points
from tail_common.parameters import load_plant_parameters


def _c(case, **kw):
    return CaseConfig(case=case, frequency_hz=kw.pop("frequency_hz", 9.2), **kw)


CASES = [
    (_c("parametric", amplitude_g=3.2), (5.0, 21.0)),
    (_c("parametric_cubic", amplitude_g=3.2, gain=1e-6), (5.0, 21.0)),
    (_c("primary", amplitude_g=0.33), (8.0, 10.5)),
    (_c("primary", amplitude_g=1.65), (8.0, 10.5)),
    (_c("primary_linear", amplitude_g=3.3, gain=5.0), (8.0, 10.5)),
    (_c("primary_cubic", amplitude_g=1.65, gain=1e-6), (8.0, 10.5)),
    (_c("primary_ppf", amplitude_g=0.33, gain=0.01, absorber_damping_ratio=0.2), (8.0, 10.5)),
    (_c("primary_ppf", amplitude_g=3.3, gain=0.5, absorber_damping_ratio=0.2), (8.0, 10.5)),
    (_c("primary_saturation", amplitude_g=0.33, gain=1.0, absorber_damping_ratio=0.2), (8.8, 9.5)),
]


def _label(case: CaseConfig) -> str:
    extra = f", G = {case.gain:g}" if case.control != "none" else ""
    return f"{case.case} {case.amplitude_g:g} g{extra}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--csv", default="out/ode_accuracy.csv")
    args = p.parse_args()
    plant = load_plant_parameters()
    settings = ValidationSettings()
    rows = []
    print("| case | window | stable runs | points (stable / unstable) | fewest on a stable run | "
          "nearest to a bifurcation | largest difference, stable points | stability agreeing | wall |")
    print("|---|---|---|---|---|---|---|---|---|")
    for case, window in CASES:
        t0 = time.perf_counter()
        theory = trace_diagram(ModulationSystem(plant, case), "frequency_hz", window)
        ode = trace_ode_diagram(plant, case, "frequency_hz", window, theory=theory)
        points = integrate_points(ode, check_points(ode, settings), settings)
        stable = [q for q in points if q.stable]
        per_run = collections.Counter((q.branch, q.run) for q in stable)
        worst = max((q.relative_difference for q in stable), default=float("nan"))
        nearest = min((q.distance_to_bifurcation for q in stable), default=float("nan"))
        agree = sum(bool(q.agrees) for q in points)
        print(f"| {_label(case)} | {window[0]:g}-{window[1]:g} Hz | {len(per_run)} | {len(stable)} / "
              f"{len(points) - len(stable)} | {min(per_run.values(), default=0)} | {1e3 * nearest:.1f} mHz | "
              f"{100 * worst:.3f} % | {agree}/{len(points)} | {time.perf_counter() - t0:.0f} s |", flush=True)
        for q in points:
            rows.append([_label(case), q.branch, q.run, f"{q.parameter:.6f}", int(q.stable), f"{q.rate_per_s:.4g}",
                         f"{q.distance_to_bifurcation:.6g}", f"{q.duration_s:.0f}",
                         *(f"{a:.6g}" for a in q.amplitudes_ue[:2]), *(f"{a:.6g}" for a in q.simulated_ue[:2]),
                         f"{q.relative_difference:.3e}", int(q.escaped), int(bool(q.agrees)),
                         f"{time.perf_counter() - t0:.0f}"])
    out = pathlib.Path(args.csv)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "branch", "run", "frequency_hz", "stable", "rate_per_s", "distance_to_bifurcation_hz",
                    "duration_s", "hb_right_ue", "hb_left_ue", "sim_right_ue", "sim_left_ue", "relative_difference",
                    "escaped", "agrees", "case_wall_s"])
        w.writerows(rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
