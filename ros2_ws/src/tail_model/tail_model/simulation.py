"""ROS-free lockstep simulation of the rig: the reference the node graph must reproduce bit for bit.

:func:`simulate` runs the same :class:`~tail_model.rig.RigSimulator` the
plant node runs, with the same sample-and-hold protocol: at sample k the rig
is measured, each tail's controller turns its measured strain into a voltage,
and that voltage acts over [t_k, t_k+1). Excitation segments pass through the
same JSON codec the topics use.

A controller is either a plain callable ``(t_s, strain_ue) -> voltage_v`` or
a :class:`SampleController` -- an object that also receives every excitation
segment (program events, the excitation frequency) and answers by exact
stamp, like ``tail_controllers.core.TailControllerCore``, the core the
controller node runs. A segment reaches the controllers when the rig takes it,
before the first sample it covers, which is what the node guarantees by
waiting for the segment covering a sample before answering it.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Iterable, Mapping, Protocol, runtime_checkable

import numpy as np

from tail_common.errors import EscapeFault
from tail_common.parameters import TAILS, PlantParameters, tail_index
from tail_common.segments import Segment, decode, encode
from tail_excitation.programs import ExcitationProgram

from .rig import RigConfig, RigSimulator, Sample

__all__ = ["TailController", "SampleController", "SimulationResult", "simulate", "run_lockstep"]

#: A per-tail controller: (sample time s, measured strain ue) -> actuator voltage V.
TailController = Callable[[float, float], float]


@runtime_checkable
class SampleController(Protocol):
    """A controller that sees the excitation segments and answers each sample by its exact stamp."""

    def push_segment(self, segment: Segment) -> None:
        """The next excitation segment, in order."""

    def step(self, t_ns: int, strain_ue: float) -> float:
        """Voltage (V) answering the sample stamped ``t_ns``."""


@dataclasses.dataclass
class SimulationResult:
    """Sampled record of a run, one row per sample k.

    Attributes
    ----------
    t_s : (n,) sample times
    strain_ue : (n, 2) measured strain, columns (right, left)
    excitation_force_ue_per_s2 : (n, 2) measured direct excitation
    base_accel_g : (n,) measured base acceleration
    voltage_v : (n, 2) actuator voltage held over [t_k, t_k+1)
    state : (n, 4) true (u1, v1, u2, v2) at t_k, after plucks
    fault : the escape that ended the run early, if any
    """

    t_s: np.ndarray
    strain_ue: np.ndarray
    excitation_force_ue_per_s2: np.ndarray
    base_accel_g: np.ndarray
    voltage_v: np.ndarray
    state: np.ndarray
    fault: EscapeFault | None

    def strain(self, tail: str) -> np.ndarray:
        """Measured strain of ``'right'`` or ``'left'``, ue."""
        return self.strain_ue[:, tail_index(tail)]


def _answer(controller: TailController | SampleController | None) -> Callable[[int, float], float] | None:
    """``(t_ns, strain_ue) -> voltage_v`` of a controller of either kind."""
    if controller is None or isinstance(controller, SampleController):
        return None if controller is None else controller.step
    return lambda t_ns, strain_ue: controller(t_ns * 1e-9, strain_ue)


def run_lockstep(
    rig: RigSimulator,
    segments: Iterable[Segment],
    n_samples: int,
    controllers: Mapping[str, TailController | SampleController] | None = None,
    on_sample: Callable[[Sample, tuple[float, float]], None] | None = None,
) -> EscapeFault | None:
    """Drive ``rig`` for ``n_samples`` samples; returns the escape fault that stopped it, if any."""
    controllers = dict(controllers or {})
    for name in controllers:
        tail_index(name)
    listeners = [c for c in controllers.values() if isinstance(c, SampleController)]
    answers = [_answer(controllers.get(name)) for name in TAILS]
    stream = iter(segments)
    voltage = [0.0, 0.0]
    for _ in range(n_samples):
        while rig.needs_segment():
            seg = next(stream, None)
            if seg is None:
                rig.hold_excitation()
                break
            seg = decode(encode(seg))
            rig.push_segment(seg)
            for listener in listeners:
                listener.push_segment(seg)
        sample = rig.measure()
        for i, answer in enumerate(answers):
            if answer is not None:
                voltage[i] = float(answer(sample.t_ns, sample.strain_ue[i]))
        held = (voltage[0], voltage[1])
        if on_sample is not None:
            on_sample(sample, held)
        try:
            rig.advance(held)
        except EscapeFault as fault:
            return fault
    return None


def simulate(
    params: PlantParameters,
    config: RigConfig,
    program: ExcitationProgram,
    duration_s: float,
    controllers: Mapping[str, TailController | SampleController] | None = None,
) -> SimulationResult:
    """Simulate ``duration_s`` of the rig (``duration_s x sample_rate_hz`` samples)."""
    n = int(round(duration_s * config.sample_rate_hz))
    rig = RigSimulator(params, config)
    rows: list = []

    def record(sample: Sample, voltage: tuple[float, float]) -> None:
        rows.append((sample.t_ns * 1e-9, *sample.strain_ue, *sample.excitation_force_ue_per_s2,
                     sample.base_accel_g, *voltage, *rig.state))

    fault = run_lockstep(rig, program.segments(), n, controllers, record)
    data = np.array(rows, dtype=float).reshape(-1, 12)
    return SimulationResult(
        t_s=data[:, 0],
        strain_ue=data[:, 1:3],
        excitation_force_ue_per_s2=data[:, 3:5],
        base_accel_g=data[:, 5],
        voltage_v=data[:, 6:8],
        state=data[:, 8:12],
        fault=fault,
    )
