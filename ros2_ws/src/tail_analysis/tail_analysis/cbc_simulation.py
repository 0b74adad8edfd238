"""A control-based continuation on the ROS-free lockstep rig: the run the node graph reproduces sample for sample.

:func:`simulate_cbc` runs :class:`tail_controllers.cbc_driver.ContinuationDriver` against
:func:`tail_model.simulation.run_lockstep` with the controllers' own cores
(``tail_controllers.core``) on the controlled tails: the driver takes every sample and
the command that answered it, and the rig pulls the driver's next segment when it
needs one -- exactly what the plant node, the controller nodes and the driver node do
in lockstep, without the middleware. The tests of the continuation and the
``cbc_s_curve`` command (``tail_bringup.cbc_s_curve``) use it; ``tail_bringup.cbc.run_cbc`` runs the same
continuation through the node graph, and its recorded points equal these, number for number
(``tail_bringup/test/test_cbc_graph.py``).
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Any, Mapping

import numpy as np

from tail_common.errors import EscapeFault
from tail_common.parameters import PlantParameters
from tail_controllers.cbc_driver import CBCDriverSettings, CBCPoint, ContinuationDriver
from tail_controllers.core import make_controllers
from tail_model.rig import RigConfig, RigSimulator
from tail_model.simulation import run_lockstep

__all__ = ["CBCSimulation", "simulate_cbc"]

#: Samples run between two checks of the driver's state.
_CHUNK_SAMPLES = 2000


@dataclasses.dataclass(frozen=True)
class CBCSimulation:
    """Outcome of :func:`simulate_cbc`: the points, and the run's samples when ``record`` was asked."""

    points: tuple[CBCPoint, ...]
    rig_time_s: float
    fault: EscapeFault | None
    t_s: np.ndarray | None = None
    strain_ue: np.ndarray | None = None
    voltage_v: np.ndarray | None = None


def simulate_cbc(plant: PlantParameters, rig: RigConfig, settings: CBCDriverSettings, *,
                 setup_parameters: Mapping[str, Any] | None = None, max_rig_time_s: float = 3600.0,
                 record: bool = False) -> CBCSimulation:
    """Run the continuation ``settings`` on the simulated rig until the driver is done (or ``max_rig_time_s``).

    ``setup_parameters``: the controllers' read-only parameters (``safety.voltage_limit_v``, ...);
    the driver's ``voltage_limit_v`` must say the same.
    """
    sim = RigSimulator(plant, rig)
    controllers = make_controllers(plant, rig, {"law": "cbc"}, setup_parameters, tails=settings.tails)
    driver = ContinuationDriver(settings, rig.sample_period_ns)
    queue: collections.deque = collections.deque()
    rows: list = []

    def stream():
        while True:
            queue.extend(driver.segments())
            if not queue:
                return
            yield queue.popleft()

    def on_sample(sample, held) -> None:
        driver.take(sample.t_ns, sample.strain_ue, held)
        if record:
            rows.append((sample.t_ns * 1e-9, *sample.strain_ue, *held))

    segments = stream()
    fault = None
    limit = int(round(max_rig_time_s * rig.sample_rate_hz))
    while not driver.done and sim.k < limit:
        fault = run_lockstep(sim, segments, min(_CHUNK_SAMPLES, limit - sim.k), controllers, on_sample)
        if fault is not None:
            break
    data = np.array(rows, dtype=float).reshape(-1, 5) if record else None
    return CBCSimulation(tuple(driver.points), sim.t_s, fault,
                         *((data[:, 0], data[:, 1:3], data[:, 3:5]) if record else (None, None, None)))
