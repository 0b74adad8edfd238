"""Test support of the identification: simulated identification experiments and bags written from them.

Simulated experiments (the tests of frf, modal, force_response_fit, the pipeline): the experiment
*design* (hit size, sweep frequency and amplitudes, the plucked start of a downward sweep) is chosen from
the true parameters, as an experimenter chooses it from a first look at the rig; the identification code
under test never sees them.

Bags of simulated identification runs, written directly (no node graph): the offline tool's test input.
Each bag holds what the recorder stores of a rig run -- both strain topics (JointState: position =
strain, effort = direct excitation), the base accelerometer (AccelStamped, m/s^2), the excitation
segments -- and the experiment metadata: the rig description and the simulator's ``rig.*`` and
``model.*`` parameters. The messages are serialized once and their stamp and values patched in place
(the rig's messages have a fixed layout), so a 70 000-sample run is written in about a second.
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import pathlib
import shutil
import struct
import tempfile

import numpy as np

from tail_bags.metadata import EXPERIMENT_KEY, encode_metadata, experiment_metadata
from tail_bags.testing import cdr, header, joint_state_bytes, string_bytes
from tail_bags.writer import BagWriter, typestore
from tail_common.config import flatten, to_mapping
from tail_common.parameters import TAILS, PlantParameters, load_plant_parameters
from tail_common.segments import encode
from tail_common.topics import BASE_ACCEL_TOPIC, SEGMENTS_TOPIC, strain_topic
from tail_excitation.programs import ExcitationProgram, HammerEvent, PluckEvent, QuietStep, program_to_mapping
from tail_model.rig import RigConfig, describe
from tail_model.simulation import SimulationResult, simulate

from .pipeline import IdentificationRun
from .plan import clamped_sweep_design, identification_plan

DEFAULT = load_plant_parameters()

#: Every identified parameter moved by 20 %, in mixed directions (the tools must not be tuned to the defaults).
PERTURBED = DEFAULT.replace(
    right={"natural_frequency_hz": 1.2 * DEFAULT.right.natural_frequency_hz,
           "linear_damping_per_s": 0.8 * DEFAULT.right.linear_damping_per_s,
           "quadratic_damping_per_ue": 1.2 * DEFAULT.right.quadratic_damping_per_ue,
           "cubic_stiffness_per_s2_ue2": 0.8 * DEFAULT.right.cubic_stiffness_per_s2_ue2,
           "parametric_gain_per_s2_g": 1.2 * DEFAULT.right.parametric_gain_per_s2_g},
    left={"natural_frequency_hz": 0.8 * DEFAULT.left.natural_frequency_hz,
          "linear_damping_per_s": 1.2 * DEFAULT.left.linear_damping_per_s,
          "quadratic_damping_per_ue": 0.8 * DEFAULT.left.quadratic_damping_per_ue,
          "cubic_stiffness_per_s2_ue2": 1.2 * DEFAULT.left.cubic_stiffness_per_s2_ue2,
          "parametric_gain_per_s2_g": 0.8 * DEFAULT.left.parametric_gain_per_s2_g},
    coupling_per_s2=1.2 * DEFAULT.coupling_per_s2,
)

CASES = {"default": DEFAULT, "perturbed": PERTURBED}


def other(tail: str) -> str:
    """The other tail's name."""
    return TAILS[1 - TAILS.index(tail)]


def linear(params: PlantParameters, tail: str) -> PlantParameters:
    """``params`` with ``tail``'s quadratic damping and cubic stiffness removed (an analytic reference)."""
    return params.replace(**{tail: {"quadratic_damping_per_ue": 0.0, "cubic_stiffness_per_s2_ue2": 0.0}})


def hammer_program(tail: str, peak_force: float, *, count: int = 5, interval_s: float = 11.0,
                   pulse_duration_s: float = 0.01, stop_tails: tuple[str, ...] | None = None,
                   double_hit_delay_s: float = 0.0, first_s: float = 0.5, tail_s: float = 10.5) -> ExcitationProgram:
    """A hammer series on ``tail``; ``stop_tails`` are brought to rest (pluck to 0) 0.5 s before each later hit."""
    events: list = [HammerEvent(at_s=first_s, tail=tail, peak_force_ue_per_s2=peak_force,
                                pulse_duration_s=pulse_duration_s, count=count, interval_s=interval_s,
                                double_hit_delay_s=double_hit_delay_s)]
    for name in (tail,) if stop_tails is None else stop_tails:
        events += [PluckEvent(at_s=first_s + i * interval_s - 0.5, tail=name, strain_ue=0.0) for i in range(1, count)]
    duration = first_s + (count - 1) * interval_s + tail_s
    return ExcitationProgram(output="exciter", steps=(QuietStep(duration),), events=tuple(events))


def run(params: PlantParameters, program: ExcitationProgram, *, clamped: str = "none", seed: int = 0,
        **rig) -> SimulationResult:
    """Simulate the whole program on the rig (noise on, as configured by default)."""
    return simulate(params, RigConfig(clamped_tail=clamped, seed=seed, **rig), program, program.duration_s)


def free_decay_record(params: PlantParameters, tail: str, strain_ue: float, duration_s: float,
                      seed: int = 0) -> SimulationResult:
    """``tail`` released from ``strain_ue`` with the other clamped."""
    program = ExcitationProgram(steps=(QuietStep(duration_s),), events=(PluckEvent(0.0, tail, strain_ue),))
    return run(params, program, clamped=other(tail), seed=seed)


def true_theta(params: PlantParameters, tail: str) -> np.ndarray:
    """(mu, mq, alpha, eta) of ``tail``."""
    p = params.tail(tail)
    return np.array([p.linear_damping_per_s, p.quadratic_damping_per_ue, p.cubic_stiffness_per_s2_ue2,
                     p.parametric_gain_per_s2_g])


def sweep_design(params: PlantParameters, tail: str, *, points: int = 10, settle_s: float = 6.0,
                 measure_s: float = 2.0) -> tuple[ExcitationProgram, float]:
    """The clamped tail's downward amplitude sweep of the identification plan, and its initial strain.

    :func:`tail_identification.plan.clamped_sweep_design` (as in the dissertation: 2.8 %
    below 2 W, from 1.5 x the trivial threshold down to 1.3 x the fold, started on the nontrivial branch).
    """
    step, start_ue = clamped_sweep_design(params, tail, points=points, settle_s=settle_s, measure_s=measure_s)
    return ExcitationProgram(output="shaker", steps=(step,)), start_ue


def run_sweep(params: PlantParameters, tail: str, seed: int = 0,
              **design) -> tuple[ExcitationProgram, SimulationResult]:
    """Simulate :func:`sweep_design` with the other tail clamped."""
    program, start_ue = sweep_design(params, tail, **design)
    initial = tuple(start_ue if name == tail else 0.0 for name in TAILS)
    return program, run(params, program, clamped=other(tail), seed=seed, initial_strain_ue=initial)


def experiment_rig(experiment) -> RigConfig:
    """The RigConfig of an identification_plan PlanExperiment (its ``rig.*`` plant parameters)."""
    return RigConfig(**{k.split(".", 1)[1]: tuple(v) if isinstance(v, list) else v for k, v in experiment.rig.items()})


@functools.lru_cache(maxsize=None)
def plan_run(case: str, name: str) -> IdentificationRun:
    """The identification plan's experiment ``name`` for ``CASES[case]``, simulated (noise on) once per session."""
    params = CASES[case]
    experiment = next(e for e in identification_plan(params) if e.name == name)
    rig = experiment_rig(experiment)
    result = simulate(params, rig, experiment.program, experiment.duration_s)
    assert result.fault is None, (case, name, result.fault)
    return IdentificationRun.from_record(name, result, experiment.program, describe(rig, f"simulated-{name}"), params,
                                         rig)


def plan_runs(case: str) -> tuple[IdentificationRun, ...]:
    """All three experiments of the plan (:func:`plan_run`)."""
    return tuple(plan_run(case, name) for name in ("clamped_right", "clamped_left", "coupled"))


G = 9.80665
_SEC, _NSEC, _A, _B = 0x01020304, 0x05060708, 1.2345678901234567e-7, 7.6543210987654321e-7


def _template(data: bytes) -> tuple[bytearray, int, int, int]:
    """The message with the sentinels' offsets: stamp, first value, second value (-1 if absent)."""
    stamp = data.find(struct.pack("<iI", _SEC, _NSEC))
    first, second = data.find(struct.pack("<d", _A)), data.find(struct.pack("<d", _B))
    assert stamp >= 0 and first >= 0
    return bytearray(data), stamp, first, second


def _accel_bytes(t_ns: int, z: float) -> bytes:
    store = typestore()
    vector = store.types["geometry_msgs/msg/Vector3"]
    accel = store.types["geometry_msgs/msg/Accel"](linear=vector(x=0.0, y=0.0, z=z), angular=vector(x=0.0, y=0.0,
                                                                                                    z=0.0))
    return cdr("geometry_msgs/msg/AccelStamped", header=header(t_ns, "shaker_head"), accel=accel)


def write_run_bag(path, run: IdentificationRun, *, rig_overrides: dict | None = None, skip_topics=(),
                  keep: np.ndarray | None = None) -> None:
    """Write ``run`` as a rig bag; ``keep`` masks samples (to lose some), ``skip_topics`` drops whole topics.

    ``run`` needs ``t_s``, ``strain_ue``, ``base_accel_g``, ``segments``, ``rig`` (the description),
    ``program``, ``simulated_rig`` and ``true_parameters`` (None: no simulator node in the metadata, as a
    bridge's bag).
    """
    t_ns = np.round(np.asarray(run.t_s) * 1e9).astype(np.int64)
    keep = np.ones(len(t_ns), bool) if keep is None else keep
    writer = BagWriter(path, segment_duration_s=1e9)
    stamp_ns = _SEC * 10**9 + _NSEC
    streams = []
    for i, tail in enumerate(TAILS):
        if strain_topic(tail) not in skip_topics:
            topic = writer.add_topic(strain_topic(tail), "sensor_msgs/msg/JointState")
            streams.append((topic, _template(joint_state_bytes(tail, stamp_ns, _A, _B, f"{tail}_tail_gage")),
                            run.strain_ue[:, i], np.zeros(len(t_ns))))
    if BASE_ACCEL_TOPIC not in skip_topics:
        topic = writer.add_topic(BASE_ACCEL_TOPIC, "geometry_msgs/msg/AccelStamped")
        streams.append((topic, _template(_accel_bytes(stamp_ns, _A)), G * np.asarray(run.base_accel_g), None))
    if SEGMENTS_TOPIC not in skip_topics:
        topic = writer.add_topic(SEGMENTS_TOPIC, "std_msgs/msg/String")
        for seg in run.segments:  # (bound to the rig's session, as the generator binds them)
            writer.put(topic, string_bytes(encode(dataclasses.replace(seg, session_id=run.rig.session_id))),
                       int(seg.start_ns))
    for k in np.flatnonzero(keep):
        sec, nsec = divmod(int(t_ns[k]), 10**9)
        for topic, (template, at_stamp, at_first, at_second), first, second in streams:
            struct.pack_into("<iI", template, at_stamp, sec, nsec)
            struct.pack_into("<d", template, at_first, float(first[k]))
            if second is not None:
                struct.pack_into("<d", template, at_second, float(second[k]))
            writer.put(topic, bytes(template), int(t_ns[k]))
    nodes = {}
    if run.simulated_rig is not None:  # (a simulated run; a bridge's has no simulator node)
        plant = {**{f"rig.{k}": v for k, v in flatten(to_mapping(run.simulated_rig)).items()},
                 **{f"model.{k}": v for k, v in flatten(to_mapping(run.true_parameters)).items()}}
        nodes["/plant_simulator"] = {"parameters": plant, "source": "direct"}
    description = {**to_mapping(run.rig), **(rig_overrides or {})}
    document = experiment_metadata(wall_clock_start_ns=1_800_000_000_000_000_000, nodes=nodes,
                                   excitation_program=program_to_mapping(run.program), rig_description=description,
                                   packages={}, revision=None)
    writer.set_custom_data(EXPERIMENT_KEY, encode_metadata(document))
    writer.close()


@functools.lru_cache(maxsize=None)
def plan_bags(case: str) -> dict[str, pathlib.Path]:
    """The plan's three runs of ``CASES[case]`` written as bags once per test session: kind -> bag path."""
    folder = pathlib.Path(tempfile.mkdtemp(prefix=f"identification_bags_{case}_"))
    atexit.register(shutil.rmtree, folder, True)
    paths = {}
    for run in plan_runs(case):
        write_run_bag(folder / run.name, run)
        paths[run.kind] = folder / run.name
    return paths
