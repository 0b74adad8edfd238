"""Simulated identification experiments on the ROS-free rig (tests of frf, modal, force_response_fit).

The experiment *design* (hit size, sweep frequency and amplitudes, the
plucked start of a downward sweep) is chosen from the true parameters, as an
experimenter chooses it from a first look at the rig; the identification
code under test never sees them.
"""

from __future__ import annotations

import functools

import numpy as np
from tail_identification.identification import IdentificationRun
from tail_identification.identification_plan import clamped_sweep_design, identification_plan
from tail_plant_sim.excitation import ExcitationProgram, HammerEvent, PluckEvent, QuietStep
from tail_plant_sim.parameters import TAILS, PlantParameters, load_plant_parameters
from tail_plant_sim.rig import RigConfig
from tail_plant_sim.simulation import SimulationResult, simulate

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

    :func:`tail_identification.identification_plan.clamped_sweep_design` (as in the dissertation: 2.8 %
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
    return IdentificationRun.from_simulation(name, result, experiment.program, rig, params)


def plan_runs(case: str) -> tuple[IdentificationRun, ...]:
    """All three experiments of the plan (:func:`plan_run`)."""
    return tuple(plan_run(case, name) for name in ("clamped_right", "clamped_left", "coupled"))
