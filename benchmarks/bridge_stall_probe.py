"""Issue 11's open question: does a recorded real-time run through the bridge stall without the main job's settle check?

    source scripts/env.sh && python benchmarks/bridge_stall_probe.py --rate-hz 1000 --duration-s 30 --collect

The main job's experiment (3 g at 18 Hz, the right tail plucked) through bridge + emulated target with
zero-law controllers, recorded by :func:`tail_bringup.recorded_run.record_run` in processes, with the
monitor's live collector (``--collect``) or without it, and no stop condition (no live settle check). It
prints the bridge's watchdog trips (a controller silent for ``watchdog_samples``: a stall), its end-of-run
account (late commands per tail) and what the recorder missed. In the main job at 1 kHz the controllers
stalled from a few seconds in (README, "Rig bridge", acceptance check 1); this run separates the job's
settle check from the recording itself. One run, a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile

from tail_bringup.emulated_rig import through_emulator
from tail_bringup.graph_spec import ControllerSpec, GraphSpec, PlantSpec
from tail_bringup.main_job import parametric_resonance_program
from tail_bringup.recorded_run import Recording, record_run
from tail_common.parameters import TAILS
from tail_excitation.generator_settings import GeneratorSettings
from tail_excitation.programs import write_program
from tail_rig_bridge.bridge_node import RUN_ACCOUNT_PREFIX


def main(argv=None) -> int:
    """Run the probe (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rate-hz", type=float, default=1000.0, help="the rig's sample rate (default 1000)")
    p.add_argument("--duration-s", type=float, default=30.0, help="rig time of the run (default 30)")
    p.add_argument("--collect", action="store_true", help="with the monitor's live collector (as the main job)")
    args = p.parse_args(argv)
    work = pathlib.Path(tempfile.mkdtemp(prefix="bridge_stall_probe_"))
    program = work / "program.yaml"
    write_program(program, parametric_resonance_program(3.0, 18.0, "right", 5.0, 0.5))
    graph = GraphSpec(PlantSpec.from_parameters({"rig.seed": 0, "rig.sample_rate_hz": args.rate_hz}),
                      GeneratorSettings(program_file=str(program)), {t: ControllerSpec({"law": "zero"}) for t in TAILS})
    graph = through_emulator(graph, work / "logs")
    run = record_run(graph, Recording(work / "bag", args.duration_s, processes=True, collect=args.collect,
                                      log_dir=work / "logs", timeout_s=20 * args.duration_s + 120))
    log = (work / "logs" / "rig_bridge.log").read_text(errors="replace")
    account = [line for line in log.splitlines() if RUN_ACCOUNT_PREFIX in line]
    print(f"rate {args.rate_hz:g} Hz, {args.duration_s:g} s, collector {'on' if args.collect else 'off'}: "
          f"watchdog trips {log.count('no command from')}, recorder missed: "
          f"{(run.bridge or {}).get('recorder_missing') or 'nothing'}")
    print(account[-1].split(RUN_ACCOUNT_PREFIX, 1)[1].strip() if account else "no end-of-run account in the log")
    print(f"logs and bag in {work}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
