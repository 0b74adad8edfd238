"""The identification experiments: what to run on the rig to identify every model parameter (ch. 2).

ROS-free. An experiment is an excitation program plus the rig settings it
needs (which tail is clamped, the initial state, the sample rate); the main
job records each through the node graph into a bag, the tests simulate them
with :func:`tail_model.simulation.simulate`, and
:mod:`tail_identification.pipeline` identifies the parameters from
either. The *design* (sweep frequency, amplitudes, starting state) is chosen
from a prior set of parameters -- what an experimenter knows from a first
look at the rig; the identification never sees them.

Three experiments (``identification_plan``):

1. ``clamped_right`` and 2. ``clamped_left``: the other tail clamped
   (ch. 2.4.3). A downward amplitude sweep on the nontrivial branch of the
   principal parametric resonance, 2.8 % below twice the clamped frequency W
   (as in the dissertation), from 1.5 x the trivial branch's threshold down to
   1.3 x the fold of the first-order force-response curve, the tail started
   on the top step's response; then the shaker stops, the tail is plucked to
   ``pluck_strain_ue`` and decays freely for ``decay_s`` (the free decay gives
   W, mu and mq; the sweep mu, mq, alpha, eta).
3. ``coupled``: both tails free, an amplitude sweep over the same amplitudes
   at the same frequency as the right tail's clamped sweep (rounded to 0.1 Hz:
   18.0 Hz for the identified tails, the dissertation's ch. 2.5 experiment),
   started on the stable coupled response with the largest amplitudes at the
   top (from the modulation equations' force-response diagram), which gives k.

Choices where the dissertation is silent: 500 Hz sampling with 2 RK4 substeps
(identification needs no 2 kHz control loop; 500 Hz keeps the 100 Hz
acquisition filter below Nyquist and quarters the messages). 250 Hz with 4
substeps would halve the main job's lockstep runs and still meets the
acceptance on the round trip, but the coupled sweep's k then carries a 6e-4
bias, 2.5 standard errors of a clean sweep with exact clamped-tail models
(``tests/test_coupling.py`` fails with it), so 500 Hz was kept; the amplitude-sweep step times of the
clamped round trip of the force-response fit's tests (6 s settle, 2 s measure, 10 steps),
a 60 s decay from 10 ue, and 6 coupled steps of 8 s settle, 2 s measure
(the slowest coupled transient decays at about 2 1/s: after 4 s its remainder, a few 1e-4 of the
response, biased k by 2.4 standard errors of a clean sweep -- ``tests/test_coupling.py``; after 8 s by
less than one).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tail_common.config import param, validate
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters
from tail_excitation.programs import AmplitudeSweepStep, ExcitationProgram, PluckEvent, QuietStep

from .coupling_fit import ClampedTailModel
from .force_response_fit import FirstOrderCoefficients

__all__ = ["PlanSettings", "PlanExperiment", "clamped_sweep_design", "clamped_experiment", "coupled_experiment",
           "identification_plan", "other_tail"]


def other_tail(tail: str) -> str:
    """The other tail's name."""
    return TAILS[1 - TAILS.index(tail)]


@dataclasses.dataclass(frozen=True)
class PlanSettings:
    """How long and how finely the identification experiments run."""

    sample_rate_hz: float = param(500.0, description="rig sample rate of the identification runs", unit="Hz", gt=0.0)
    integrator_substeps: int = param(2, description="RK4 steps per sample", ge=1, le=64)
    sweep_points: int = param(10, description="steps of each clamped amplitude sweep", ge=4)
    settle_s: float = param(6.0, description="settle time of a clamped sweep step", unit="s", gt=0.0)
    measure_s: float = param(2.0, description="measure window of every sweep step", unit="s", gt=0.0)
    decay_s: float = param(60.0, description="free decay after each clamped sweep", unit="s", gt=0.0)
    pluck_strain_ue: float = param(10.0, description="strain the free decay starts from", unit="ue", gt=0.0)
    coupled_points: int = param(6, description="steps of the coupled amplitude sweep", ge=3)
    coupled_settle_s: float = param(8.0, description="settle time of a coupled sweep step", unit="s", gt=0.0)
    seed: int = param(0, description="measurement-noise seed of the first experiment (then +1 each)", ge=0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class PlanExperiment:
    """One identification experiment: the program and the plant-node parameters (``rig.*``) it runs with."""

    name: str
    description: str
    program: ExcitationProgram
    rig: dict

    @property
    def duration_s(self) -> float:
        """Rig time of the whole program."""
        return float(self.program.duration_s)


def _rig(settings: PlanSettings, clamped: str, seed: int, strain=(0.0, 0.0), velocity=(0.0, 0.0)) -> dict:
    return {"rig.sample_rate_hz": settings.sample_rate_hz, "rig.integrator_substeps": settings.integrator_substeps,
            "rig.clamped_tail": clamped, "rig.seed": seed, "rig.initial_strain_ue": [float(x) for x in strain],
            "rig.initial_velocity_ue_per_s": [float(x) for x in velocity]}


def clamped_sweep_design(params: PlantParameters, tail: str, *, points: int = 10, settle_s: float = 6.0,
                         measure_s: float = 2.0) -> tuple[AmplitudeSweepStep, float]:
    """The downward amplitude sweep of one clamped tail and the strain it starts from (module docstring).

    From the first-order curve (:class:`~tail_identification.force_response_fit.FirstOrderCoefficients`):
    the top amplitude is 1.5 x the trivial branch's threshold (so the start cannot settle
    on the trivial branch), the bottom 1.3 x the fold; the tail starts at the top's response amplitude.
    """
    w_hz = params.clamped_frequency_hz(tail)
    frequency_hz = round(2.0 * w_hz * 0.972, 2)
    W, omega = 2.0 * math.pi * w_hz, 2.0 * math.pi * frequency_hz
    model = ClampedTailModel.from_parameters(params, tail)
    first = FirstOrderCoefficients.from_parameters(model.values[:4], W, omega)
    a = np.linspace(1.0, params.well_edge_ue(tail), 20000)
    force = first.force_g(a)
    top = 1.5 * float(np.hypot(first.gamma, first.lam))
    bottom = 1.3 * float(force.min())
    upper = a > a[np.argmin(force)]
    start_ue = float(np.interp(top, force[upper], a[upper]))
    if not start_ue < 0.6 * params.well_edge_ue(tail):
        raise ConfigError(f"the {tail} tail's sweep design would start at {start_ue:.4g} ue, beyond 60 % of its well "
                          f"edge {params.well_edge_ue(tail):.4g} ue")
    step = AmplitudeSweepStep(frequency_hz=frequency_hz, start_g=round(bottom, 3), stop_g=round(top, 3),
                              step_g=round((top - bottom) / (points - 1), 4), settle_s=settle_s, measure_s=measure_s,
                              direction="down")
    return step, start_ue


def clamped_experiment(params: PlantParameters, tail: str, settings: PlanSettings = PlanSettings(),
                       seed: int | None = None) -> PlanExperiment:
    """``tail`` alone (the other clamped): the downward amplitude sweep, then a pluck and its free decay."""
    step, start_ue = clamped_sweep_design(params, tail, points=settings.sweep_points, settle_s=settings.settle_s,
                                          measure_s=settings.measure_s)
    sweep_end = ExcitationProgram(output="shaker", steps=(step,)).duration_s
    program = ExcitationProgram(output="shaker", steps=(step, QuietStep(settings.decay_s)),
                                events=(PluckEvent(sweep_end, tail, settings.pluck_strain_ue),))
    strain = tuple(start_ue if t == tail else 0.0 for t in TAILS)
    return PlanExperiment(f"clamped_{tail}",
                          f"{tail} tail alone ({other_tail(tail)} clamped): amplitude sweep {step.stop_g:g} -> "
                          f"{step.start_g:g} g at {step.frequency_hz:g} Hz, then a "
                          f"{settings.pluck_strain_ue:g} ue pluck "
                          f"and {settings.decay_s:g} s of free decay",
                          program, _rig(settings, other_tail(tail), settings.seed if seed is None else seed, strain))


def coupled_experiment(params: PlantParameters, settings: PlanSettings = PlanSettings(),
                       seed: int | None = None) -> PlanExperiment:
    """Both tails free: an amplitude sweep down the stable coupled response (module docstring)."""
    from tail_analysis.continuation import trace_diagram
    from tail_analysis.modulation import CaseConfig, ModulationSystem

    clamped, _ = clamped_sweep_design(params, "right", points=settings.coupled_points)
    frequency_hz = round(clamped.frequency_hz, 1)
    top, bottom = clamped.stop_g, clamped.start_g
    system = ModulationSystem(params, CaseConfig(case="parametric", amplitude_g=top, frequency_hz=frequency_hz))
    diagram = trace_diagram(system, "amplitude_g", (0.0, 1.1 * top))
    at_bottom = {branch for _, _, branch in diagram.stable_states_at(bottom)}
    candidates = [(float(np.sum(a)), x) for x, a, branch in diagram.stable_states_at(top)
                  if branch in at_bottom and np.max(a) > 1.0]
    if not candidates:
        raise ConfigError(f"no stable coupled response spans {bottom:g}..{top:g} g at {frequency_hz:g} Hz for these "
                          "parameters; choose another sweep")
    _, x = max(candidates, key=lambda c: c[0])
    omega = math.pi * frequency_hz  # the response frequency Omega / 2, rad/s
    step = AmplitudeSweepStep(frequency_hz=frequency_hz, start_g=bottom, stop_g=top,
                              step_g=round((top - bottom) / (settings.coupled_points - 1), 4),
                              settle_s=settings.coupled_settle_s, measure_s=settings.measure_s, direction="down")
    program = ExcitationProgram(output="shaker", steps=(step,))
    # u ~ p cos(omega t) + q sin(omega t) under ab = F cos(Omega t) (ModulationSystem.time_series): at t = 0
    # u = p and u' = omega q.
    return PlanExperiment("coupled", f"both tails free: amplitude sweep {top:g} -> {bottom:g} g at {frequency_hz:g} Hz",
                          program, _rig(settings, "none", settings.seed + 2 if seed is None else seed, x[0::2],
                                        omega * x[1::2]))


def identification_plan(params: PlantParameters, settings: PlanSettings = PlanSettings()) -> list[PlanExperiment]:
    """The three experiments, each with its own noise seed (settings.seed, +1, +2)."""
    return [clamped_experiment(params, "right", settings, settings.seed),
            clamped_experiment(params, "left", settings, settings.seed + 1),
            coupled_experiment(params, settings, settings.seed + 2)]
