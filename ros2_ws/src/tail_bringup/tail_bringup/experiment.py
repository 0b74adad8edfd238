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
      excitation_program: {...}            # tail_excitation.programs's program schema (steps, events)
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

import dataclasses
import datetime
import json
import math
import pathlib
import re
import shutil
from typing import Any, Mapping

import yaml

from tail_analysis.sweep_summary import plot_response_curves, response_ratio, step_responses, write_csv
from tail_bags.reader import read_bag
from tail_common.config import flatten, from_mapping, param, validate
from tail_common.errors import ConfigError, InvalidRunError
from tail_common.files import check_output_dir, load_yaml_file
from tail_common.parameters import TAILS
from tail_common.segments import OPEN_END
from tail_excitation.generator_settings import GeneratorSettings
from tail_excitation.programs import ExcitationProgram, program_from_mapping, write_program

from .graph_spec import ControllerSpec, GraphSpec, PlantSpec

__all__ = ["Experiment", "PluckPlan", "SummarySettings", "load_experiment", "experiment_from_mapping",
           "preset_names", "preset_path", "run"]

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
    plant: PlantSpec
    controllers: dict  # tail -> ControllerSpec, or None for no controller
    program: ExcitationProgram
    summary: SummarySettings
    document: dict

    @property
    def ratio(self) -> float:
        """Response frequency over excitation frequency for the summary."""
        if self.summary.response == "auto":
            return response_ratio(self.program.output)
        return 0.5 if self.summary.response == "subharmonic" else 1.0

    def graph(self, program_file: pathlib.Path, program: ExcitationProgram | None = None) -> GraphSpec:
        """The run's graph, the generator playing ``program_file`` (the runner adds duration and start-up waits).

        ``program``: the program itself when ``program_file`` is not written yet (checks only).
        """
        present = [t for t in TAILS if self.controllers.get(t) is not None]
        wait = "both" if len(present) == 2 else present[0] if present else "none"
        generator = GeneratorSettings(program_file=str(program_file))
        return GraphSpec(self.plant.replace(wait_for_controllers=wait), generator, self.controllers,
                         program=program)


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
    """Flat plant-node parameter overrides, each name known and each value valid (``PlantSpec`` checks)."""
    flat = flatten(overrides)
    for name in sorted(flat):
        if name in RUNNER_PLANT_KEYS:
            raise ConfigError(f"experiment.plant.{name} is set by the runner; use experiment.duration_s or "
                              "experiment.controllers instead")
    PlantSpec.from_parameters(flat, where="experiment.plant")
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
            try:
                controllers[t] = ControllerSpec(_mapping(controllers[t], f"experiment.controllers.{t}"))
            except ConfigError as err:
                raise ConfigError(f"experiment.controllers.{t}: {err}") from None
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
    plant_spec = PlantSpec.from_parameters(plant, where="experiment.plant")
    _check_controllers(controllers, plant_spec, program)
    experiment = Experiment(name, texts["description"], texts["reference"], float(duration_s), plant_spec, controllers,
                            program, summary, dict(document))
    experiment.graph(pathlib.Path("-"), program)  # (the graph's own checks: hardware limits, rates, base acceleration)
    return experiment


def _check_controllers(controllers: Mapping, plant: PlantSpec, program: ExcitationProgram) -> None:
    """Start each tail's controller core for the rig and apply the program's controller events, in order.

    What the run's controllers would refuse -- a law that cannot start (a
    neural network trained for another rate), a schedule entry naming an
    unknown or read-only parameter or a value the law cannot run with -- is
    refused here, before anything runs, with the same one-line reason
    (``run_experiment --check`` checks everything the run checks).
    """
    from tail_controllers.core import TailControllerCore
    from tail_controllers.settings import with_parameters
    from tail_excitation.programs import ControllerEvent
    from tail_model.rig import load_rig_config

    rig = plant.rig or load_rig_config(plant.rig_file or None)
    events = sorted((e for e in program.events if isinstance(e, ControllerEvent)), key=lambda e: e.at_s)
    for tail in TAILS:
        spec = controllers.get(tail)
        if spec is None:
            continue
        try:
            core = TailControllerCore(tail, spec.setup(tail), spec.settings(tail), rig)
        except ConfigError as err:
            raise ConfigError(f"experiment.controllers.{tail}: {err}") from None
        for event in events:
            if event.tail not in (tail, "both"):
                continue
            try:
                settings = with_parameters(core.settings, event.parameters, core.setup)
                if event.enabled is not None:
                    settings = dataclasses.replace(settings, enabled=event.enabled)
                core.configure(settings)
            except ConfigError as err:
                raise ConfigError(f"the {tail} controller would refuse its change at {event.at_s:g} s "
                                  f"(experiment.schedule or a controller event): {err}") from None


def _preset_dir() -> pathlib.Path:
    """``config/experiments`` beside the source, or in the installed share directory."""
    source = pathlib.Path(__file__).resolve().parents[1] / "config" / PRESET_DIR
    if source.is_dir():
        return source
    from ament_index_python.packages import get_package_share_directory

    return pathlib.Path(get_package_share_directory("tail_bringup")) / "config" / PRESET_DIR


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
    if not path.exists():
        raise ConfigError(f"experiment file {source} does not exist (and is no preset; see --list)")
    doc = load_yaml_file(path, "experiment file")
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


def run(experiment: Experiment, bag: pathlib.Path, output: pathlib.Path, *, processes: bool = False,
        domain_id: int | None = None, progress=None, recorder: Mapping[str, Any] | None = None,
        live: bool = False) -> dict:
    """Run a checked experiment into ``bag`` and write its summary into ``output``; returns summary.json's content.

    With ``live`` a SampleCollector also watches the run, and the summary
    adds the response curve computed from the live samples (``live_steps``)
    and whether it equals the one read from the bag.
    """
    for path, what in ((bag, "bag"), (output, "summary folder")):
        if path.exists():
            raise ConfigError(f"{what} {path} exists already; choose another (nothing was overwritten)")
    check_output_dir(output.parent, "summary folder's parent")
    check_output_dir(bag.parent, "bag folder")
    output.mkdir(parents=True)
    try:
        return _run(experiment, bag, output, processes=processes, domain_id=domain_id, progress=progress,
                    recorder=recorder, live=live)
    except (ConfigError, InvalidRunError) as err:
        # A failed run leaves nothing in the way of its rerun: no summary folder, the bag set aside (kept).
        shutil.rmtree(output, ignore_errors=True)
        kept = _set_aside(bag, "invalid" if isinstance(err, InvalidRunError) else "failed")
        raise type(err)(f"{err}" + (f" (its bag is kept as {kept})" if kept else "")) from None
    except BaseException:
        shutil.rmtree(output, ignore_errors=True)
        _set_aside(bag, "failed")
        raise


def _set_aside(bag: pathlib.Path, why: str) -> pathlib.Path | None:
    """Rename the bag of a run that did not complete to ``<bag>.<why>-<UTC time>``; the new path, or None."""
    if not bag.exists():
        return None
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    target = bag.with_name(f"{bag.name}.{why}-{stamp}")
    try:
        bag.rename(target)
    except OSError:
        return bag
    return target


def _run(experiment: Experiment, bag: pathlib.Path, output: pathlib.Path, *, processes, domain_id, progress, recorder,
         live) -> dict:
    from .recorded_run import Recording, record_run

    program_file = output / "excitation_program.yaml"
    write_program(program_file, experiment.program)
    experiment_file = output / "experiment.yaml"
    experiment_file.write_text(yaml.safe_dump(experiment.document, sort_keys=False))
    watched = {}

    def keep(collector) -> bool:  # never stops the run; keeps the live collector for the summary
        watched["collector"] = collector
        return False

    recording = Recording(bag, experiment.duration_s, processes=processes, collect=live, recorder=recorder or {},
                          experiment=experiment.document, experiment_file=str(experiment_file), log_dir=output / "logs")
    result = record_run(experiment.graph(program_file), recording, domain_id=domain_id,
                        stop=keep if live else None, progress=progress)
    data = read_bag(bag)
    rows = step_responses(data.t_s, data.strain_ue, data.segments, ratio=experiment.ratio,
                          run_window_s=experiment.summary.run_window_s)
    rate_hz = data.metadata["rig_description"]["sample_rate_hz"]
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
