"""The main job's identification part: record the identification experiments as bags, identify, report.

``spec`` is the main job's :class:`~tail_bringup.main_job.MainJobSpec` (seed, processes, bag folder).

After its open- and closed-loop runs the main job runs the three experiments of
:func:`~tail_identification.plan.identification_plan` (each clamped tail's amplitude
sweep and free decay, the coupled sweep) through the node graph, each recorded as a bag under
``--bag-dir``, identifies the plant parameters from those bags
(:func:`~tail_identification.pipeline.identify_bags`), re-runs the coupled sweep on the rig
simulator with the identified parameters, writes ``identified_plant_parameters.yaml`` (the plant loads
it as is: ``model_file``) and prints the table parameter / true / identified +/- interval / error.

Choices where the dissertation is silent:

* The experiment design's prior and the "true" column are the plant's own parameter set (the shipped
  identified set; the true values are read back from each bag's metadata).
* The runs are open loop with no controller in the loop (``wait_for_controllers:=none``): a zero-law
  controller answering every sample cost a round trip per sample for nothing (0 V). What holds the
  plant back instead is the recorder's pacing (:mod:`tail_bringup.recorded_run`): free-running without
  it at 500 Hz, the recorder lost about a fifth of the samples of a 140 s run (the identification
  refuses such a bag, :class:`~tail_identification.pipeline.IdentificationRun`); paced, it loses none.
* The recordings close a bag segment every ``SEGMENT_DURATION_S`` = 5 s instead of the recorder's default
  1 s (measured: the paced run goes about 1.6x as fast; what a crash can lose grows to 5 s of an
  experiment that is rerun).
* ``--skip-identification`` leaves the part out.

Through the rig bridge (``--rig emulator``) the same experiments run through the bridge and the emulated
target in real time, each experiment's rig facts (rate, substeps, clamped tail, seed, initial state,
noise) handed to both by :func:`~tail_bringup.emulated_rig.through_emulator` (the calibration file in
the experiment's log folder). No recorder paces a real-time rig: samples lost between target and bridge
or missed by the recorder are counted per experiment (``realtime``: the bridge's account) and show as
gaps in the bag's stamps, which the identification refuses (one line naming the first gap) -- the part
then reports that line instead of a table (``error``). The true values are the emulated target's model
(the shipped parameter set; a bridge's bag carries no model), and the coupled sweep is re-simulated on
the experiment's rig configuration.
"""

from __future__ import annotations

import dataclasses
import pathlib
import time

from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, load_plant_parameters
from tail_excitation.generator_settings import GeneratorSettings
from tail_excitation.programs import write_program
from tail_identification.pipeline import (
    IdentificationRun,
    format_report,
    identify_bags,
    report_rows,
    reproduce_response,
    write_parameter_file,
)
from tail_identification.plan import PlanSettings, identification_plan

from .emulated_rig import through_emulator
from .graph_spec import GraphSpec, PlantSpec
from .realtime_report import format_realtime, realtime_account
from .recorded_run import Recording, record_run
from .run_output import watched_run

__all__ = ["run_identification", "print_identification"]

PARAMETER_FILE = "identified_plant_parameters.yaml"
#: Bag segment length of the identification recordings (s): closing a segment (MCAP summary, metadata with
#: every node's parameters, fsyncs) every second cost a run paced by its recorder about 40 % of its speed
#: (in one process); a crash loses at most this much of an experiment that is rerun anyway.
SEGMENT_DURATION_S = 5.0


def run_identification(spec, out: pathlib.Path) -> dict:
    """Record the plan's experiments, identify from the bags, write the parameter file; the summary's part."""
    wall0 = time.monotonic()
    params = load_plant_parameters()
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    bags, walls, rigs, realtime = [], {}, {}, {}
    plan = identification_plan(params, PlanSettings(seed=spec.seed))
    print(f"identification: {len(plan)} experiments, {sum(e.duration_s for e in plan):g} s of rig time recorded "
          "open loop, then identified from the bags -- this takes minutes (ETA on each progress line)", flush=True)
    for experiment in plan:
        program_file = out / f"identification_{experiment.name}_program.yaml"
        write_program(program_file, experiment.program)
        bag = pathlib.Path(spec.bag_dir) / f"main_job_identification_{experiment.name}_{stamp}"
        # Open loop: no controller in the loop; the recorder paces the plant.
        graph = GraphSpec(PlantSpec.from_parameters({**experiment.rig, "wait_for_controllers": "none"}),
                          GeneratorSettings(program_file=str(program_file)), {t: None for t in TAILS})
        log_dir = out / f"logs_identification_{experiment.name}"
        rigs[experiment.name] = graph.plant.rig
        if spec.rig == "emulator":
            graph = through_emulator(graph, log_dir)
        with watched_run(experiment.name.replace("_", " "), log_dir, experiment.duration_s) as progress:
            run = record_run(graph, Recording(bag, experiment.duration_s, processes=spec.processes,
                                              recorder={"segment_duration_s": SEGMENT_DURATION_S}, log_dir=log_dir,
                                              security=spec.security),
                             domain_id=spec.ros_domain_id, progress=progress)
        if run.fault:
            raise ConfigError(f"identification experiment {experiment.name} faulted: {run.fault}")
        bags.append(bag)
        walls[experiment.name] = run.wall_s
        if run.bridge is not None:
            realtime[experiment.name] = realtime_account(run.bridge)
    try:
        ident, runs = identify_bags(bags)
    except ConfigError as err:
        if spec.rig == "sim":
            raise
        return {"bags": [str(b) for b in bags], "error": str(err), "refused": _refusals(bags), "realtime": realtime,
                "run_wall_time_s": walls, "wall_time_s": time.monotonic() - wall0}
    true = runs[0].true_parameters or params  # (a bridge's bag: the emulated target's model, the shipped set)
    coupled = next(r for r in runs if r.kind == "coupled")
    if coupled.simulated_rig is None:  # (a bridge's bag: re-simulate on the experiment's rig)
        coupled = dataclasses.replace(coupled, simulated_rig=rigs["coupled"])
    comparison = reproduce_response(coupled, ident.parameters)
    write_parameter_file(out / PARAMETER_FILE, ident)
    rows = [{"parameter": r["parameter"], "unit": r["unit"], "true": r["true"], "identified": r["estimate"].value,
             "low": r["estimate"].low, "high": r["estimate"].high, "relative_error": r["error"],
             "in_interval": r["contains"], "source": r["source"]} for r in report_rows(ident, true)]
    return {"bags": [str(b) for b in bags], "parameter_file": str(out / PARAMETER_FILE), "parameters": rows,
            "report": format_report(ident, true),
            "response_check": {"worst_relative_error": comparison.worst_relative_error,
                               "steps": len(comparison.force_g)},
            "run_wall_time_s": walls, "wall_time_s": time.monotonic() - wall0,
            **({"realtime": realtime} if realtime else {})}


def _refusals(bags) -> dict:
    """Bag -> the line refusing it, for every bag that is refused on its own (not only the first)."""
    out = {}
    for bag in bags:
        try:
            IdentificationRun.from_bag(bag)
        except ConfigError as err:
            out[str(bag)] = str(err)
    return out


def print_identification(part: dict) -> None:
    """Print the identification part of the summary."""
    print(f"identification from the job's own bags ({len(part['bags'])} experiments, "
          f"{part['wall_time_s']:.1f} s wall): clamped sweeps + free decays, coupled sweep")
    for name, account in part.get("realtime", {}).items():
        for line in format_realtime(account, controllers=False):
            print(f"  {name}: {line}")
    if "error" in part:
        print(f"  not identified: {part['error']}")
        for bag, why in part.get("refused", {}).items():
            if why != part["error"]:
                print(f"  also refused: {why}")
        return
    for line in part["report"].splitlines():
        print(f"  {line}")
    check = part["response_check"]
    print(f"  the identified parameters reproduce the measured coupled response curve: largest amplitude error "
          f"{100 * check['worst_relative_error']:.3f} % over {check['steps']} steps")
    print(f"  wrote {part['parameter_file']} (plant model_file)")
