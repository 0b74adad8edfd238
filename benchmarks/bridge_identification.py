"""Acceptance check 5 of the rig bridge: the identification from bags recorded through the bridge, beside lockstep.

    bash scripts/run_main_job.sh --rig emulator --output-dir out/main_job_emulator
    source scripts/env.sh && python benchmarks/bridge_identification.py out/main_job_emulator/summary.json

Reads the identification part of a main job run through the bridge and the emulated target (``--rig
emulator``: the plan's three experiments recorded in real time through bridge + target, identified from
those bags) and puts it beside the lockstep identification of the same plan (seed from the summary's
job; the plan's experiments simulated ROS-free, which the lockstep main job's bags equal bit for bit:
README "Identification"). Prints a Markdown table: per parameter the true value, each identification
with half its 95 % interval and whether it holds the truth, and the difference bridge - lockstep in
lockstep half-intervals. Exit code 1 when the bridge's identification was refused or misses an interval
that the lockstep one holds.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from tail_common.parameters import load_plant_parameters
from tail_identification.pipeline import IdentificationRun, identify, report_rows
from tail_identification.plan import PlanSettings, identification_plan
from tail_identification.testing import experiment_rig
from tail_model.rig import describe
from tail_model.simulation import simulate


def lockstep_rows(seed: int) -> dict:
    """parameter -> (identified, half interval, in interval) of the plan simulated with ``seed``."""
    params = load_plant_parameters()
    runs = []
    for e in identification_plan(params, PlanSettings(seed=seed)):
        rig = experiment_rig(e)
        result = simulate(params, rig, e.program, e.duration_s)
        runs.append(IdentificationRun.from_record(e.name, result, e.program, describe(rig, f"s{e.name}"), params, rig))
    return {r["parameter"]: (r["estimate"].value, 0.5 * (r["estimate"].high - r["estimate"].low), r["contains"],
                             r["true"]) for r in report_rows(identify(runs), params)}


def main(argv=None) -> int:
    """Print the table (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("summary", help="summary.json of a main job run with --rig emulator")
    p.add_argument("--seed", type=int, default=0, help="the job's --seed (default 0)")
    args = p.parse_args(argv)
    summary = json.loads(pathlib.Path(args.summary).read_text())
    part = summary.get("identification")
    if not part:
        print(f"bridge_identification: {args.summary} has no identification part", file=sys.stderr)
        return 2
    for name, account in part.get("realtime", {}).items():
        print(f"{name}: {account.get('samples')} samples, {account.get('lost_samples')} lost between target and "
              f"bridge, recorder missed: {account.get('recorder_missing') or 'nothing'}")
    if "error" in part:
        print(f"the bridge's bags were refused: {part['error']}")
        return 1
    lockstep = lockstep_rows(args.seed)
    print("| parameter | true | lockstep identified (+/- 95 %) | in | bridge identified (+/- 95 %) | in | "
          "bridge - lockstep (lockstep half-intervals) |")
    print("|---|---|---|---|---|---|---|")
    worse = 0
    for row in part["parameters"]:
        value, half, inside, true = lockstep[row["parameter"]]
        bridge_half = 0.5 * (row["high"] - row["low"])
        worse += int(inside and not row["in_interval"])
        print(f"| {row['parameter']} | {true:.6g} | {value:.6g} +/- {half:.3g} | {'yes' if inside else 'NO'} | "
              f"{row['identified']:.6g} +/- {bridge_half:.3g} | {'yes' if row['in_interval'] else 'NO'} | "
              f"{(row['identified'] - value) / half:+.3f} |")
    check = part["response_check"]
    print(f"coupled response re-simulated with the bridge's identified parameters: largest amplitude error "
          f"{100 * check['worst_relative_error']:.3f} % over {check['steps']} steps")
    return 1 if worse else 0


if __name__ == "__main__":
    raise SystemExit(main())
