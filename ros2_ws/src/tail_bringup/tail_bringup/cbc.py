"""A control-based continuation through the node graph: plant, cbc controllers, the driver node, a recorder.

:func:`run_cbc` brings up the graph in one executor (lockstep, like
:func:`tail_bringup.recorded_run.record_run`, which it uses): the plant
simulator, a controller per controlled tail starting on the ``cbc`` law (the
same start :func:`tail_analysis.cbc_simulation.simulate_cbc` makes), the
:class:`~tail_controllers.cbc_driver_node.CBCDriverNode` in the excitation
generator's place, and the bag recorder. The run ends when the driver is done
(or at ``max_rig_time_s``); the points are read back from the bag's
``/cbc/points`` (the recorded documents are what the run returns, so what a
caller sees is what the bag holds).

Choices: in-process only (the driver must be in the graph's executor to be
asked whether it is done; across processes it runs as ``ros2 run
tail_controllers cbc_driver`` beside ``ros2 launch tail_bringup rig.launch.py``
without a generator); the driver holds its first trial until the plant, every
controller and the recorder subscribe to the segments, and the plant waits for
the driver's strain subscriptions, so the run starts at sample 0 and is
deterministic. In lockstep the plant waits (rig time stands still) while the
driver fits a window and computes the next trial; on a loaded machine that can
take longer than the controllers' wall-clock watchdog (1 s), whose trip would
ramp the command from 0 V and make the run depend on the machine's speed, so
:func:`cbc_graph` sets ``safety.watchdog_timeout_s`` to
:data:`LOCKSTEP_WATCHDOG_TIMEOUT_S` unless ``controller_setup`` says otherwise
(the rig bridge runs in real time and keeps the 1 s watchdog). For the same
reason the plant's ``command_timeout_s`` (after which it holds a controller's
last command and stops waiting for it) is raised to the same value unless the
given plant spec already differs from the default: a continuation is only
meaningful with every command answered.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any, Mapping

from tail_bags.reader import json_documents
from tail_common.config import flatten, to_mapping
from tail_common.topics import CBC_POINT_SCHEMA, CBC_POINTS_TOPIC
from tail_controllers.cbc_driver import CBCDriverSettings
from tail_plant_sim.settings import PlantNodeSettings

from .graph_spec import ControllerSpec, GraphSpec, PlantSpec
from .recorded_run import RecordedRun, Recording, record_run

__all__ = ["CBCRun", "cbc_graph", "run_cbc", "LOCKSTEP_WATCHDOG_TIMEOUT_S"]

#: Controllers' watchdog and the plant's command timeout (wall s) in a lockstep continuation (module docstring).
LOCKSTEP_WATCHDOG_TIMEOUT_S = 600.0


@dataclasses.dataclass(frozen=True)
class CBCRun:
    """Outcome of :func:`run_cbc`: the recorded run and the points as the bag holds them."""

    run: RecordedRun
    points: tuple[dict, ...]


def cbc_graph(settings: CBCDriverSettings, plant: PlantSpec | None = None,
              controller_setup: Mapping[str, Any] | None = None) -> GraphSpec:
    """The graph a continuation runs on: no generator, a ``cbc`` controller on each of ``settings.tails``."""
    plant = plant or PlantSpec()
    waits = "both" if len(settings.tails) == 2 else settings.tails[0]
    changes = {"wait_for_controllers": waits}
    if plant.settings.mode == "lockstep" and plant.settings.command_timeout_s == PlantNodeSettings().command_timeout_s:
        changes["command_timeout_s"] = LOCKSTEP_WATCHDOG_TIMEOUT_S
    plant = plant.replace(**changes)
    setup = dict(controller_setup or {})
    if plant.settings.mode == "lockstep":
        setup.setdefault("safety.watchdog_timeout_s", LOCKSTEP_WATCHDOG_TIMEOUT_S)
    controllers = {t: (ControllerSpec({"law": "cbc", **setup}) if t in settings.tails else None)
                   for t in ("right", "left")}
    return GraphSpec(plant=plant, generator=None, controllers=controllers)


def run_cbc(settings: CBCDriverSettings, bag_path: str | pathlib.Path, *, plant: PlantSpec | None = None,
            controller_setup: Mapping[str, Any] | None = None, max_rig_time_s: float = 3600.0,
            domain_id: int | None = None, timeout_s: float | None = None) -> CBCRun:
    """Run the continuation ``settings`` on the graph, recorded into ``bag_path`` (module docstring).

    ``controller_setup``: the controllers' read-only parameters (``safety.voltage_limit_v``), which the
    driver's ``voltage_limit_v`` must repeat.
    """
    from rclpy.parameter import Parameter

    from tail_controllers.cbc_driver_node import CBCDriverNode

    graph = cbc_graph(settings, plant, controller_setup)
    overrides = [Parameter(f"cbc.{k}", value=list(v) if isinstance(v, tuple) else v)
                 for k, v in flatten(to_mapping(settings)).items()]
    # plant + controllers + recorder subscribe to the segments
    overrides.append(Parameter("min_segment_subscribers", value=2 + len(settings.tails)))
    holder: list = []

    def driver(context):
        holder.append(CBCDriverNode(context=context, parameter_overrides=overrides))
        return holder[0]

    recording = Recording(pathlib.Path(bag_path), max_rig_time_s, timeout_s=timeout_s)
    run = record_run(graph, recording, domain_id=domain_id, extra_nodes=(driver,), extra_strain_subscribers=1,
                     stop=lambda _: bool(holder) and holder[0].done)
    return CBCRun(run, tuple(json_documents(run.bag_path, CBC_POINTS_TOPIC, CBC_POINT_SCHEMA)))
