"""A complete frequency-response diagram by continuation, against the same curve by direct-simulation sweeps.

Both produce the parametric frequency response of preset ``fig2_12`` (3.2 g, open loop):

* continuation (``response_curves``' core): every branch over the preset's 5-21 Hz -- the trivial one, those
  emanating from its pitchforks (switched onto), the isolated ones (multi-start Newton seeds) --
  with stability, folds, pitchforks located and labelled;
* direct simulation: up and down stepped-sine sweeps over 15.5-20.0 Hz in 0.1 Hz steps (the
  dissertation's experiment) with the batch engine, both directions in one batch, settling
  ``--settle-s`` at each step and fitting the response over 4 s; it gives the stable responses
  the sweeps happen to follow, no unstable branch and no isolated one.

Usage: ``source scripts/env.sh && python benchmarks/response_diagram.py [--repeats 3] [--settle-s 30]``
"""

from __future__ import annotations

import argparse
import statistics
import time

from tail_analysis.census import SimulationSettings, sweep
from tail_analysis.response_curves import load_presets, run_curves
from tail_common.parameters import load_plant_parameters


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--settle-s", type=float, default=30.0)
    args = p.parse_args()
    plant = load_plant_parameters()
    preset = load_presets()["fig2_12"]
    wall, cpu = [], []
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        (diagram,) = run_curves(plant, preset)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    t_cont, c_cont = statistics.median(wall), statistics.median(cpu)
    points = sum(len(b.parameter) for b in diagram.branches)
    settings = SimulationSettings(settle_s=args.settle_s, measure_s=4.0)
    t0, c0 = time.perf_counter(), time.process_time()
    result = sweep(plant, [preset.curves[0][1]], "frequency_hz", preset.sweep_values, settings)
    t_sweep, c_sweep = time.perf_counter() - t0, time.process_time() - c0
    print("parametric frequency response, 3.2 g, open loop (preset fig2_12); wall and CPU (process) time")
    print("| method | what it gives | wall (s) | CPU (s) | ratio wall / CPU |")
    print("|---|---|---|---|---|")
    print(f"| continuation (median of {args.repeats}) | {len(diagram.branches)} branches, {points} points, "
          f"{len(diagram.bifurcations())} bifurcations, stability | {t_cont:.2f} | {c_cont:.2f} | 1 |")
    print(f"| up + down sweeps, {len(preset.sweep_values)} steps, {args.settle_s:g} s + 4 s each | "
          f"{len(result.parameter)} stable responses | {t_sweep:.1f} | {c_sweep:.1f} | "
          f"{t_sweep / t_cont:.0f} / {c_sweep / c_cont:.0f} |")


if __name__ == "__main__":
    main()
