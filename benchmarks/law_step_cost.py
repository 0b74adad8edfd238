"""Per-sample cost of the controller core for each law, against the pass-through law in the same run.

Steps :class:`tail_controllers.core.TailControllerCore` (the per-sample work the controller node and
``simulate()`` share: events, the law, the velocity estimator, the tracker, the safety layer and the
power meter) ``--samples`` times on a 9 Hz strain at the rig's 2 kHz, for every law but ``neural``
(whose shipped weights are for 1 kHz), interleaved over ``--repeats`` rounds; reports the median time
per sample, its ratio to the ``zero`` law (the baseline) and its share of the 500 us sample period.
This is what the laws add; the rest of a node's per-sample time is rclpy message handling
(``benchmarks/lockstep_rtf.py``).

Usage: ``source scripts/env.sh && python benchmarks/law_step_cost.py [--samples 20000] [--repeats 5]``
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

from tail_common.parameters import load_plant_parameters
from tail_controllers.core import make_controllers
from tail_controllers.settings import LAW_NAMES
from tail_model.rig import RigConfig

LAWS = tuple(law for law in LAW_NAMES if law != "neural")


def _seconds_per_sample(law: str, samples: int) -> float:
    rig = RigConfig()
    core = make_controllers(load_plant_parameters(), rig, {"law": law})["right"]
    period_ns = int(round(1e9 / rig.sample_rate_hz))
    strain = [10.0 * math.sin(2.0 * math.pi * 9.0 * k / rig.sample_rate_hz) for k in range(samples)]
    t0 = time.perf_counter()
    for k, y in enumerate(strain):
        core.step(k * period_ns, y)
    return (time.perf_counter() - t0) / samples


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=20000)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    runs = {law: [] for law in LAWS}
    for _ in range(args.repeats):
        for law in LAWS:
            runs[law].append(_seconds_per_sample(law, args.samples))
    base = statistics.median(runs["zero"])
    period_s = 1.0 / RigConfig().sample_rate_hz
    print(f"controller core per sample, 2 kHz, median of {args.repeats} interleaved rounds of {args.samples} samples")
    print("| law | us per sample | x zero law | share of the 500 us period |")
    print("|---|---|---|---|")
    for law in LAWS:
        t = statistics.median(runs[law])
        print(f"| {law} | {t * 1e6:.1f} | {t / base:.2f} | {100 * t / period_s:.1f} % |")


if __name__ == "__main__":
    main()
