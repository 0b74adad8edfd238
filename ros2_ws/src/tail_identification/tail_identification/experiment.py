"""run_experiment: one command runs an experiment file through the node graph into a bag, then summarises it.

An experiment file (YAML; every key is checked, an unknown one is refused)::

    experiment:
      name: ch2_frequency_sweep_3p2g       # names the bag (bags/<name>) and the summary folder
      description: Frequency sweep at 3.2 g, forward and backward
      reference: dissertation ch. 2.7, Fig. 2.12
      seed: 0                              # measurement-noise seed (the plant's rig.seed)
      duration_s: 0                        # rig time to run; 0 = the program's length
      plant: {}                            # plant-node parameter overrides, e.g. rig.integrator_substeps: 2
      controllers:                         # each tail's controller-node parameters; null = no controller
        right: {law: zero}
        left: {law: zero}
      excitation_program: {...}            # tail_plant_sim.excitation's program schema (steps, events)
      plucks:                              # optional: pluck at every step (e.g. every sweep point)
        every_step: {tail: right, strain_ue: 5.0, after_s: 0.5}
      schedule:                            # optional: controller changes at program times
        - at_s: 20.0
          tail: both                       # right | left | both
          enabled: true                    # switch the law's output on/off (bumpless)
          parameters: {cubic_velocity.gain_s_per_ue2: 2.0e-4}
      summary:
        response: auto                     # auto (shaker: 1/2, exciter: 1), subharmonic or primary
        run_window_s: 2.0                  # window of a steady sine step

``plucks`` and ``schedule`` compile into the program's ``pluck`` and
``controller`` events (the controller applies its events at the first sample
at or after ``at_s``: deterministic in lockstep). A schedule is impossible --
and refused before anything runs -- if an entry falls outside the run, names
a tail without a controller, or changes nothing.

``run_experiment <file or preset> [--bag DIR] [--output-dir DIR] [--processes] [--set KEY=VALUE ...]``
runs it (in one process by default) with a progress bar and ETA on stderr,
records everything into the bag (``bags/<name>``), then reads the bag back
and writes ``<output-dir>/<name>/``: ``summary.csv`` (steady amplitude and
phase of each tail at every measured step, up and down), ``response_curve.png``,
``summary.json``, ``experiment.yaml`` (as run) and ``excitation_program.yaml``.
``--set excitation_program.steps.0.settle_s=2`` edits the document before it
is checked (a shortened variant of a preset); ``--check`` only validates and
prints the plan; ``--list`` lists the presets (``config/experiments/``).
Bad input -- an unknown key, an impossible schedule, an existing bag or
summary folder -- is one line on stderr, exit code 2, and nothing is written.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import re
import sys
import time
from typing import Any, Mapping

import yaml
from tail_plant_sim.config import ConfigError, flatten, from_mapping, param, to_mapping, unflatten, validate
from tail_plant_sim.excitation import ExcitationProgram, program_from_mapping, program_to_mapping, write_program
from tail_plant_sim.parameters import TAILS, PlantParameters, load_plant_parameters
from tail_plant_sim.plant_node import PlantNodeSettings
from tail_plant_sim.rig import RigConfig, load_rig_config
from tail_plant_sim.segments import OPEN_END

from .bag_reader import read_bag
from .bag_writer import BagError
from .sweep_summary import plot_response_curves, response_ratio, step_responses, write_csv

__all__ = ["Experiment", "PluckPlan", "SummarySettings", "load_experiment", "experiment_from_mapping",
           "preset_names", "preset_path", "run", "main"]

PRESET_DIR = "experiments"
TOP_KEYS = ("name", "description", "reference", "seed", "duration_s", "plant", "controllers", "excitation_program",
            "plucks", "schedule", "summary")
SCHEDULE_KEYS = ("at_s", "tail", "enabled", "parameters")
SCHEDULE_TAILS = ("right", "left", "both")
#: Plant parameters the runner sets itself.
RUNNER_PLANT_KEYS = ("duration_s", "shutdown_when_done", "min_strain_subscribers", "wait_for_controllers")
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclasses.dataclass(frozen=True)
class PluckPlan:
    """Pluck one tail at the start of every step (each sweep point counts as one), ``after_s`` into it."""

    tail: str = param(description="tail plucked", choices=TAILS)
    strain_ue: float = param(description="release strain", unit="ue")
    after_s: float = param(0.5, description="delay after the step starts", unit="s", ge=0.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class SummarySettings:
    """How the summary reads the run (see :mod:`.sweep_summary`)."""

    response: str = param("auto", description="response frequency: auto (shaker 1/2, exciter 1), subharmonic "
                          "or primary", choices=("auto", "subharmonic", "primary"))
    run_window_s: float = param(2.0, description="window at the end of a steady sine step", unit="s", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A checked experiment, compiled for the graph (see the module docstring)."""

    name: str
    description: str
    reference: str
    duration_s: float
    plant: dict
    controllers: dict
    program: ExcitationProgram
    summary: SummarySettings
    document: dict

    @property
    def ratio(self) -> float:
        """Response frequency over excitation frequency for the summary."""
        if self.summary.response == "auto":
            return response_ratio(self.program.output)
        return 0.5 if self.summary.response == "subharmonic" else 1.0

    def plant_parameters(self) -> dict:
        """Plant-node parameters of the run (the runner adds duration and start-up waits)."""
        present = [t for t in TAILS if self.controllers.get(t) is not None]
        wait = "both" if len(present) == 2 else present[0] if present else "none"
        return {**self.plant, "wait_for_controllers": wait}


def _mapping(value: Any, where: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {value!r}")
    return dict(value)


def _only(data: Mapping, allowed, where: str) -> None:
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ConfigError(f"unknown key {where}.{unknown[0]}; accepted: {', '.join(allowed)}")


def _check_plant(overrides: Mapping[str, Any]) -> dict:
    """Flat plant-node parameter overrides, each name known and each value valid."""
    flat = flatten(overrides)
    model = flatten(to_mapping(load_plant_parameters(flat.get("model_file") or None)))
    rig = flatten(to_mapping(load_rig_config(flat.get("rig_file") or None)))
    settings = flatten(to_mapping(PlantNodeSettings()))
    known = ({"model_file", "rig_file"} | {f"model.{k}" for k in model} | {f"rig.{k}" for k in rig}
             | set(settings))
    for name in sorted(flat):
        if name in RUNNER_PLANT_KEYS:
            raise ConfigError(f"experiment.plant.{name} is set by the runner; use experiment.duration_s or "
                              "experiment.controllers instead")
        if name not in known:
            raise ConfigError(f"unknown key experiment.plant.{name}; accepted: plant-node parameters "
                              "(model.*, rig.*, mode, command_timeout_s, ...)")
    for prefix, cls, base in (("model.", PlantParameters, model), ("rig.", RigConfig, rig)):
        changed = {k[len(prefix):]: v for k, v in flat.items() if k.startswith(prefix)}
        if changed:
            from_mapping(cls, unflatten({**base, **changed}), where=f"experiment.plant.{prefix[:-1]}")
    from_mapping(PlantNodeSettings, {k: v for k, v in flat.items() if k in settings}, where="experiment.plant",
                 require_all=False)
    return flat


def _pluck_events(plan: PluckPlan, program: ExcitationProgram) -> list[dict]:
    """A pluck event at the start of every step of ``program`` (sweep points included)."""
    events, seen = [], set()
    for seg in program.segments():
        if seg.step is None or seg.step.kind == "end":
            break
        if seg.step.index not in seen:
            seen.add(seg.step.index)
            events.append({"kind": "pluck", "at_s": seg.start_ns * 1e-9 + plan.after_s, "tail": plan.tail,
                           "strain_ue": plan.strain_ue})
        if seg.end_ns == OPEN_END:
            break
    return events


def _schedule_events(schedule: Any, controllers: Mapping, end_s: float) -> list[dict]:
    if schedule is None:
        return []
    if not isinstance(schedule, list):
        raise ConfigError("experiment.schedule must be a list of controller changes")
    events = []
    for i, entry in enumerate(schedule):
        where = f"experiment.schedule[{i}]"
        entry = _mapping(entry, where)
        _only(entry, SCHEDULE_KEYS, where)
        for key in ("at_s", "tail"):
            if key not in entry:
                raise ConfigError(f"{where} needs {key}")
        at_s, tail = entry["at_s"], entry["tail"]
        if isinstance(at_s, bool) or not isinstance(at_s, (int, float)) or not math.isfinite(at_s) or at_s < 0:
            raise ConfigError(f"{where}.at_s = {at_s!r} must be a time >= 0 s")
        if not at_s < end_s:
            raise ConfigError(f"{where}.at_s = {at_s:g} s is not before the end of the run ({end_s:g} s): "
                              "impossible schedule")
        if tail not in SCHEDULE_TAILS:
            raise ConfigError(f"{where}.tail = {tail!r}; accepted: {', '.join(SCHEDULE_TAILS)}")
        for t in TAILS if tail == "both" else (tail,):
            if controllers.get(t) is None:
                raise ConfigError(f"{where} changes the {t} controller, but experiment.controllers.{t} is null: "
                                  "impossible schedule")
        if "enabled" not in entry and "parameters" not in entry:
            raise ConfigError(f"{where} changes nothing; give enabled and/or parameters")
        event = {"kind": "controller", "at_s": float(at_s), "tail": tail}
        if "enabled" in entry:
            if not isinstance(entry["enabled"], bool):
                raise ConfigError(f"{where}.enabled = {entry['enabled']!r} must be true or false")
            event["enabled"] = entry["enabled"]
        if "parameters" in entry:
            parameters = _mapping(entry["parameters"], f"{where}.parameters")
            if not parameters:
                raise ConfigError(f"{where}.parameters is empty")
            event["parameters"] = flatten(parameters)
        events.append(event)
    return events


def experiment_from_mapping(document: Mapping[str, Any]) -> Experiment:
    """Check an experiment document and compile it (see the module docstring); ConfigError on bad input."""
    doc = _mapping(document, "the experiment file")
    if set(doc) == {"experiment"}:
        doc = _mapping(doc["experiment"], "experiment")
    _only(doc, TOP_KEYS, "experiment")
    for key in ("name", "excitation_program"):
        if key not in doc:
            raise ConfigError(f"experiment.{key} is missing")
    name = doc["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigError(f"experiment.name = {name!r} must be letters, digits, '.', '_' or '-' (it names the bag)")
    texts = {}
    for key in ("description", "reference"):
        texts[key] = doc.get(key, "")
        if not isinstance(texts[key], str):
            raise ConfigError(f"experiment.{key} must be text")
    plant = _check_plant(_mapping(doc.get("plant"), "experiment.plant"))
    if "seed" in doc:
        if "rig.seed" in plant:
            raise ConfigError("give the seed once: experiment.seed or experiment.plant.rig.seed, not both")
        seed = doc["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"experiment.seed = {seed!r} must be an integer >= 0")
        plant["rig.seed"] = seed
    controllers = _mapping(doc.get("controllers", {t: {"law": "zero"} for t in TAILS}), "experiment.controllers")
    _only(controllers, TAILS, "experiment.controllers")
    for t in TAILS:
        if t not in controllers:
            raise ConfigError(f"experiment.controllers.{t} is missing (null = no controller on that tail)")
        if controllers[t] is not None:
            controllers[t] = flatten(_mapping(controllers[t], f"experiment.controllers.{t}"))
    if all(controllers[t] is None for t in TAILS) and plant.get("mode", "lockstep") == "lockstep":
        raise ConfigError("experiment.controllers: both are null, so the lockstep plant would run free and outpace "
                          "every subscriber, the recorder included; give at least one tail a controller "
                          "(law: zero is open loop)")
    program_doc = _mapping(doc["excitation_program"], "experiment.excitation_program")
    base = program_from_mapping(program_doc, where="experiment.excitation_program")
    duration_s = doc.get("duration_s", 0.0)
    if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float)) or not duration_s >= 0:
        raise ConfigError(f"experiment.duration_s = {duration_s!r} must be a time >= 0 s (0 = the program's length)")
    if duration_s == 0:
        if base.duration_s is None:
            raise ConfigError("the excitation program runs until stopped: give experiment.duration_s > 0")
        duration_s = base.duration_s
    events = list(program_doc.get("events") or [])
    plucks = _mapping(doc.get("plucks"), "experiment.plucks")
    _only(plucks, ("every_step",), "experiment.plucks")
    if "every_step" in plucks:
        plan = from_mapping(PluckPlan, _mapping(plucks["every_step"], "experiment.plucks.every_step"),
                            where="experiment.plucks.every_step", require_all=False)
        events += [e for e in _pluck_events(plan, base) if e["at_s"] < duration_s]
    events += _schedule_events(doc.get("schedule"), controllers, float(duration_s))
    program_doc = {**program_doc, "events": events}
    program = program_from_mapping(program_doc, where="experiment.excitation_program")
    summary = from_mapping(SummarySettings, _mapping(doc.get("summary"), "experiment.summary"),
                           where="experiment.summary", require_all=False)
    return Experiment(name, texts["description"], texts["reference"], float(duration_s), plant, controllers,
                      program, summary, dict(document))


def _preset_dir() -> pathlib.Path:
    """``config/experiments`` beside the source, or in the installed share directory."""
    source = pathlib.Path(__file__).resolve().parents[1] / "config" / PRESET_DIR
    if source.is_dir():
        return source
    from ament_index_python.packages import get_package_share_directory

    return pathlib.Path(get_package_share_directory("tail_identification")) / "config" / PRESET_DIR


def preset_names() -> list[str]:
    """Names of the shipped experiment presets."""
    return sorted(p.stem for p in _preset_dir().glob("*.yaml"))


def preset_path(name: str) -> pathlib.Path:
    """File of preset ``name``."""
    path = _preset_dir() / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"no experiment preset {name!r}; presets: {', '.join(preset_names())}")
    return path


def _read_document(source: str) -> dict:
    path = pathlib.Path(source)
    if not path.is_file() and not source.endswith((".yaml", ".yml")) and source in preset_names():
        path = preset_path(source)
    if not path.is_file():
        raise ConfigError(f"experiment file {source} does not exist (and is no preset; see --list)")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path} is not valid YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{path} must hold a YAML mapping")
    return dict(doc)


def _apply_set(doc: dict, assignment: str) -> None:
    """Apply ``--set a.b.0.c=VALUE`` (VALUE parsed as YAML) to the document, in place."""
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r} must be KEY=VALUE")
    key, text = assignment.split("=", 1)
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ConfigError(f"--set {assignment!r}: the value is not valid YAML") from None
    node: Any = doc["experiment"] if set(doc) == {"experiment"} else doc
    parts = key.split(".")
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(f"--set {key}: {part!r} is not an index of a list of {len(node)}")
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if part not in node:
                    raise ConfigError(f"--set {key}: there is no {'.'.join(parts[:i + 1])} in the experiment")
                node = node[part]
        else:
            raise ConfigError(f"--set {key}: {'.'.join(parts[:i])} is not a mapping or list")


def load_experiment(source: str, assignments: tuple[str, ...] = ()) -> Experiment:
    """Read an experiment file (or preset name), apply ``--set`` assignments, check and compile it."""
    doc = _read_document(source)
    for assignment in assignments:
        _apply_set(doc, assignment)
    try:
        return experiment_from_mapping(doc)
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from None


class _ProgressBar:
    """Progress bar with ETA on a stream: redrawn in place on a terminal, a line every 10 % otherwise."""

    def __init__(self, experiment: Experiment, stream=sys.stderr, width: int = 30):
        self.total_s = experiment.duration_s
        self.stream = stream
        self.width = width
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.wall0 = time.monotonic()
        self.last_decile = -1
        self.labels = []
        for seg in experiment.program.segments():
            if seg.step is None or seg.step.kind == "end":
                break
            self.labels.append((seg.start_ns * 1e-9, f"step {seg.step.index + 1}/{seg.step.count} {seg.step.label} "
                                                     f"({seg.step.stage})"))
            if seg.end_ns == OPEN_END:
                break

    def label(self, t_s: float) -> str:
        current = ""
        for start, text in self.labels:
            if start > t_s:
                break
            current = text
        return current

    def __call__(self, t_s: float) -> None:
        fraction = min(1.0, t_s / self.total_s) if self.total_s > 0 else 1.0
        wall = time.monotonic() - self.wall0
        eta = wall * (1.0 - fraction) / fraction if fraction > 0 else math.inf
        filled = int(round(fraction * self.width))
        text = (f"[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f}%  rig {t_s:7.1f}/"
                f"{self.total_s:.1f} s  {self.label(t_s)}  ETA {eta:.0f} s" if math.isfinite(eta) else
                f"[{'.' * self.width}]   0.0%  starting")
        if self.tty:
            self.stream.write("\r" + text[:160].ljust(160))
            if fraction >= 1.0:
                self.stream.write("\n")
        elif int(fraction * 10) > self.last_decile:
            self.last_decile = int(fraction * 10)
            self.stream.write(text + "\n")
        self.stream.flush()


def run(experiment: Experiment, bag: pathlib.Path, output: pathlib.Path, *, processes: bool = False,
        domain_id: int | None = None, progress=None, recorder: Mapping[str, Any] | None = None,
        live: bool = False) -> dict:
    """Run a checked experiment into ``bag`` and write its summary into ``output``; returns summary.json's content.

    With ``live`` a SampleCollector also watches the run, and the summary
    adds the response curve computed from the live samples (``live_steps``)
    and whether it equals the one read from the bag.
    """
    from .recorded_run import record_run

    for path, what in ((bag, "bag"), (output, "summary folder")):
        if path.exists():
            raise ConfigError(f"{what} {path} exists already; choose another (nothing was overwritten)")
    output.mkdir(parents=True)
    program_file = output / "excitation_program.yaml"
    write_program(program_file, experiment.program)
    experiment_file = output / "experiment.yaml"
    experiment_file.write_text(yaml.safe_dump(experiment.document, sort_keys=False))
    controllers = {t: experiment.controllers.get(t) for t in TAILS}
    watched = {}

    def keep(collector) -> bool:  # never stops the run; keeps the live collector for the summary
        watched["collector"] = collector
        return False

    result = record_run(bag, experiment.plant_parameters(), {"program_file": str(program_file)}, controllers,
                        duration_s=experiment.duration_s, processes=processes, domain_id=domain_id,
                        collect=live, stop=keep if live else None,
                        progress=progress, recorder=recorder, experiment=experiment.document,
                        program=program_to_mapping(experiment.program), experiment_file=str(experiment_file),
                        log_dir=output / "logs")
    data = read_bag(bag)
    rows = step_responses(data.t_s, data.strain_ue, data.segments, ratio=experiment.ratio,
                          run_window_s=experiment.summary.run_window_s)
    rate_hz = data.metadata["nodes"]["/plant_simulator"]["parameters"]["rig.sample_rate_hz"]
    write_csv(output / "summary.csv", rows)
    plot_response_curves(output / "response_curve.png", rows, f"{experiment.name}: {experiment.description}")
    summary = {
        "experiment": experiment.name,
        "description": experiment.description,
        "reference": experiment.reference,
        "bag": str(bag),
        "rig_time_s": float(data.t_s[-1]) if len(data.t_ns) else 0.0,
        "samples": int(len(data.t_ns)),
        "samples_expected": int(round(experiment.duration_s * rate_hz)),
        "wall_time_s": result.wall_s,
        "fault": result.fault,
        "recording_complete": data.info.complete,
        "dropped_messages": data.info.recording.get("dropped"),
        "response_ratio": experiment.ratio,
        "steps": [dataclasses.asdict(r) for r in rows],
    }
    if live:
        record = watched["collector"].record()
        live_rows = step_responses(record.t_s, record.strain_ue, tuple(experiment.program.segments()),
                                   ratio=experiment.ratio, run_window_s=experiment.summary.run_window_s)
        summary["live_steps"] = [dataclasses.asdict(r) for r in live_rows]
        summary["live_equals_bag"] = live_rows == rows
    (output / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _plan(experiment: Experiment) -> str:
    p = experiment.program
    events = {}
    for e in p.events:
        events[e.kind] = events.get(e.kind, 0) + 1
    return (f"{experiment.name}: {experiment.description}\n  {p.step_count()} steps, {p.output} output, "
            f"{experiment.duration_s:g} s of rig time; events: "
            + (", ".join(f"{n} {k}" for k, n in sorted(events.items())) or "none")
            + f"\n  controllers: " + ", ".join(f"{t} {experiment.controllers.get(t) or 'none'}" for t in TAILS))


def _parse(argv) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="run_experiment", description=__doc__.splitlines()[0])
    p.add_argument("experiment", nargs="?", help="experiment file, or the name of a preset (see --list)")
    p.add_argument("--bag", help="bag to create (default bags/<name>)")
    p.add_argument("--output-dir", default="out/experiments", help="summary folder's parent (default out/experiments)")
    p.add_argument("--processes", action="store_true", help="run each node in its own process")
    p.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default: ROS_DOMAIN_ID)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="change the experiment document before it is checked (repeatable)")
    p.add_argument("--check", action="store_true", help="only check the experiment and print its plan")
    p.add_argument("--list", action="store_true", help="list the presets")
    args = p.parse_args(argv)
    if not args.list and not args.experiment:
        p.error("give an experiment file or preset name (or --list)")
    return args


def main(argv=None) -> None:
    """Entry point of ``ros2 run tail_identification run_experiment``."""
    args = _parse(sys.argv[1:] if argv is None else argv)
    if args.list:
        for name in preset_names():
            doc = _read_document(str(preset_path(name)))
            print(f"{name}: {doc.get('experiment', doc).get('description', '')}")
        return
    try:
        experiment = load_experiment(args.experiment, tuple(args.set))
        if args.check:
            print(_plan(experiment))
            return
        bag = pathlib.Path(args.bag or f"bags/{experiment.name}")
        output = pathlib.Path(args.output_dir) / experiment.name
        print(_plan(experiment), flush=True)
        summary = run(experiment, bag, output, processes=args.processes, domain_id=args.domain_id,
                      progress=_ProgressBar(experiment))
    except (ConfigError, BagError) as err:
        print(f"run_experiment: error: {err}", file=sys.stderr)
        raise SystemExit(2)
    except KeyboardInterrupt:
        raise SystemExit(130)
    print(f"{experiment.name}: {summary['samples']} samples, {summary['rig_time_s']:.1f} s rig time in "
          f"{summary['wall_time_s']:.1f} s wall; {len(summary['steps'])} steps summarised")
    if summary["fault"]:
        print(f"  fault: {summary['fault']}")
    print(f"  bag {bag}; summary {output}/summary.csv, response_curve.png, summary.json")
    raise SystemExit(1 if summary["fault"] else 0)


if __name__ == "__main__":
    main()
