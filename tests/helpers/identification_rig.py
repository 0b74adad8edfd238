"""Simulated identification experiments on the ROS-free rig (tests of frf, modal, force_response_fit).

The experiment *design* (hit size, sweep frequency and amplitudes, the
plucked start of a downward sweep) is chosen from the true parameters, as an
experimenter chooses it from a first look at the rig; the identification
code under test never sees them.
"""

from __future__ import annotations

import math

import numpy as np
from tail_identification.force_response_fit import FirstOrderCoefficients
from tail_plant_sim.excitation import AmplitudeSweepStep, ExcitationProgram, HammerEvent, PluckEvent, QuietStep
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
    """A downward amplitude sweep on the nontrivial branch (as in the dissertation: 2.8 % below 2 W).

    From the first-order curve: the top amplitude is 1.5 x the trivial branch's
    threshold (so the start cannot settle on the trivial branch) and the
    bottom 1.3 x the fold; the tail starts at the top's response amplitude.
    Returns the program and the initial strain.
    """
    w_hz = params.clamped_frequency_hz(tail)
    frequency_hz = round(2.0 * w_hz * 0.972, 2)
    W, omega = 2.0 * math.pi * w_hz, 2.0 * math.pi * frequency_hz
    first = FirstOrderCoefficients.from_parameters(true_theta(params, tail), W, omega)
    a = np.linspace(1.0, params.well_edge_ue(tail), 20000)
    force = first.force_g(a)
    fold = float(force.min())
    top = 1.5 * float(np.hypot(first.gamma, first.lam))
    bottom = 1.3 * fold
    upper = a > a[np.argmin(force)]
    start_ue = float(np.interp(top, force[upper], a[upper]))
    assert start_ue < 0.6 * params.well_edge_ue(tail), "sweep design would reach the well edge"
    step = AmplitudeSweepStep(frequency_hz=frequency_hz, start_g=round(bottom, 3), stop_g=round(top, 3),
                              step_g=round((top - bottom) / (points - 1), 4), settle_s=settle_s, measure_s=measure_s,
                              direction="down")
    return ExcitationProgram(output="shaker", steps=(step,)), start_ue


def run_sweep(params: PlantParameters, tail: str, seed: int = 0,
              **design) -> tuple[ExcitationProgram, SimulationResult]:
    """Simulate :func:`sweep_design` with the other tail clamped."""
    program, start_ue = sweep_design(params, tail, **design)
    initial = tuple(start_ue if name == tail else 0.0 for name in TAILS)
    return program, run(params, program, clamped=other(tail), seed=seed, initial_strain_ue=initial)
