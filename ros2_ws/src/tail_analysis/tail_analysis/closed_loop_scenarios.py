"""Closed-loop scenarios on the full two-tail ODE with the discrete laws (the README's Controllers table).

Every run is :func:`tail_model.simulation.simulate` with the controller cores the
nodes run (:func:`tail_controllers.core.make_controllers`), measured strain with
noise, the 100 Hz acquisition filter and the default (observer) velocity
estimate. Amplitudes are least-squares fits at the response frequency
(:func:`tail_common.signal_fits.harmonic_fit`). The tests
(``tail_analysis/test/test_closed_loop.py``) assert the dissertation's claims on
these scenarios, and ``scripts/controller_study.py`` prints the figures the
README quotes from the same ones.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from tail_common.parameters import load_plant_parameters
from tail_common.signal_fits import harmonic_fit
from tail_controllers.core import TailControllerCore, make_controllers
from tail_excitation.programs import (
    ExcitationProgram,
    FrequencySweepStep,
    HammerEvent,
    PluckEvent,
    QuietStep,
    SineStep,
)
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients
from tail_model.rig import RigConfig
from tail_model.simulation import simulate

PLANT = load_plant_parameters()
RIG = RigConfig()
CUBIC_GAIN = 1.0e-4  # s/ue^2: the gain this project reports for parametric suppression at 3 g
LINEAR_GAIN = 6.0  # 1/s: comparable -- the cubic law's equivalent damping 3/4 G (w a)^2 at its amplitudes (4-8 1/s)


def run(program, duration_s, parameters=None, plant=PLANT, rig=RIG, setup=None):
    controllers = make_controllers(plant, rig, parameters, setup) if parameters is not None else None
    result = simulate(plant, rig, program, duration_s, controllers)
    if result.fault is not None:
        raise result.fault
    return result, controllers


def amplitudes(result, t0, t1, frequency_hz):
    m = (result.t_s >= t0) & (result.t_s < t1)
    return np.array([harmonic_fit(result.t_s[m], result.strain_ue[m, i], frequency_hz).amplitude for i in range(2)])


def parametric(amplitude_g=3.0, pluck_ue=5.0, both=False):
    plucks = (PluckEvent(0.5, "right", pluck_ue),) + ((PluckEvent(0.5, "left", pluck_ue),) if both else ())
    return ExcitationProgram(output="shaker", steps=(SineStep(amplitude_g, 18.0, 0.0, 0.0),), events=plucks)


@functools.lru_cache(maxsize=None)
def open_loop_parametric():
    """3 g, 18 Hz, 5 ue pluck: 14 s (the main job's experiment settles in about 10 s)."""
    result, _ = run(parametric(), 14.0)
    return result


def settling_time_s(t, x, frequency_hz, tolerance=0.1):
    """Last time the two-period amplitude is more than ``tolerance`` away from its final value."""
    window = 2.0 / frequency_hz
    ends = np.arange(t[0] + window, t[-1], 0.25 / frequency_hz)
    amplitude = np.array([harmonic_fit(t[(t >= e - window) & (t < e)], x[(t >= e - window) & (t < e)],
                                       frequency_hz).amplitude for e in ends])
    final = amplitude[ends > ends[-1] - 1.0].mean()
    outside = np.flatnonzero(np.abs(amplitude - final) > tolerance * final)
    return ends[outside[-1]]


def floquet_threshold_g(extra_damping_per_s):
    """Base acceleration at which the trivial response of the linearised ODE loses stability at 18 Hz.

    Ideal linear velocity feedback -G u' is the damping mu + G/2. The monodromy matrix comes from
    the project's batch integrator with 1e-6 ue initial conditions (the nonlinear terms vanish).
    """
    params = PLANT.replace(right={"linear_damping_per_s": PLANT.right.linear_damping_per_s + extra_damping_per_s},
                           left={"linear_damping_per_s": PLANT.left.linear_damping_per_s + extra_damping_per_s})
    c = ModelCoefficients.from_parameters(params)
    w, period = 2 * math.pi * 18.0, 1.0 / 18.0
    eps = 1e-6 * np.eye(4)

    def largest_multiplier(f_g):
        tr = integrate(c, tuple(eps), 0.0, period, period / 400, lambda t: (f_g * np.cos(w * t), 0.0, 0.0))
        return np.abs(np.linalg.eigvals(tr.final_state / 1e-6)).max()

    lo, hi = 0.0, 10.0
    for _ in range(22):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if largest_multiplier(mid) > 1.0 else (mid, hi)
    return hi


def growth(amplitude_g, parameters):
    """Amplitude ratio over 4 s (late / early) of a 1 ue pluck: > 1 grows, < 1 decays."""
    result, _ = run(parametric(amplitude_g, pluck_ue=1.0), 6.0, parameters)
    early, late = amplitudes(result, 1.0, 2.0, 9.0), amplitudes(result, 5.0, 6.0, 9.0)
    return late.max() / early.max()


def sweep_amplitudes(program, result):
    """{(direction, frequency): (right, left)} from each measure stage of a frequency sweep."""
    out = {}
    for s in program.segments():
        if s.step is None or s.step.stage != "measure":
            continue
        m = (result.t_s * 1e9 >= s.start_ns) & (result.t_s * 1e9 < s.end_ns)
        out[(s.step.direction, s.step.frequency_hz)] = tuple(
            harmonic_fit(result.t_s[m], result.strain_ue[m, i], s.step.frequency_hz).amplitude for i in range(2))
    return out


def sweep(settle_s, measure_s):
    return ExcitationProgram(output="exciter",
                             steps=(FrequencySweepStep(1.0, 8.5, 9.3, 0.2, settle_s, measure_s, "up_down"),))


def jump(amplitudes, tail):
    """Largest relative difference between the up and the down sweep at one frequency."""
    return max(abs(amplitudes[("up", f)][tail] - amplitudes[("down", f)][tail])
               / max(amplitudes[("up", f)][tail], amplitudes[("down", f)][tail])
               for d, f in amplitudes if d == "down")


class RecordingCore(TailControllerCore):
    """A controller core that keeps its velocity estimates (``estimates``, ue/s, one per sample)."""

    def step(self, t_ns, strain_ue):
        voltage = super().step(t_ns, strain_ue)
        self.estimates.append(self.velocity_ue_per_s)
        return voltage


def estimator_run(program, duration_s, method, gain=5.0):
    controllers = make_controllers(PLANT, RIG, {"law": "linear_velocity", "linear_velocity.gain_per_s": gain,
                                                "velocity.method": method})
    recording = {}
    for tail, core in controllers.items():
        core.__class__ = RecordingCore
        core.estimates = []
        recording[tail] = core
    result = simulate(PLANT, RIG, program, duration_s, recording)
    return result, recording


def estimator_comparison(scenario, gain=5.0):
    """{method: (trajectory deviation (R, L), right velocity-estimate error)} against ideal -G u' feedback.

    Ideal linear velocity feedback -G u' is the damping mu + G/2: the reference closed loop.
    Deviations are rms(u - u_ideal) / rms(u_ideal); the velocity error is rms over the run after 0.1 s
    against the true strain rate at the middle of the hold interval.
    """
    if scenario == "hammer":  # a hit on the right tail; the closed loop decays at G/2 = 2.5 1/s
        program = ExcitationProgram(output="shaker", steps=(QuietStep(0.0),),
                                    events=(HammerEvent(0.1, "right", 2e5),))
        duration = 1.5
    else:  # exciter at 8.4 Hz, off the 9.25 Hz design frequency; settles in 2 s
        program = ExcitationProgram(output="exciter", steps=(SineStep(1.0, 8.4, 0.0, 0.0),))
        duration = 3.0
    ideal_plant = PLANT.replace(right={"linear_damping_per_s": PLANT.right.linear_damping_per_s + gain / 2},
                                left={"linear_damping_per_s": PLANT.left.linear_damping_per_s + gain / 2})
    ideal = simulate(ideal_plant, RIG, program, duration).state[:, [0, 2]]
    out = {}
    for method in ("lowpass", "observer"):
        result, cores = estimator_run(program, duration, method, gain)
        u = result.state[:, [0, 2]]
        deviation = np.sqrt(np.mean((u - ideal) ** 2, axis=0) / np.mean(ideal ** 2, axis=0))
        v_true = result.state[:, 1]
        v_target = np.concatenate([0.5 * (v_true[:-1] + v_true[1:]), v_true[-1:]])  # mid-hold interval
        after = result.t_s > 0.1
        v_est = np.array(cores["right"].estimates)
        error = np.sqrt(np.mean((v_est[after] - v_target[after]) ** 2) / np.mean(v_target[after] ** 2))
        out[method] = (deviation, error)
    return out


PRIMARY_HZ = 9.0  # the open-loop resonance of both tails under 0.33 g of the exciter (~65 ue)


def primary(amplitude_g=0.33, frequency_hz=PRIMARY_HZ):
    return ExcitationProgram(output="exciter", steps=(SineStep(amplitude_g, frequency_hz, 0.0, 0.0),))


@functools.lru_cache(maxsize=None)
def open_loop_primary(amplitude_g):
    # The open loop is damped by its quadratic damping only (~1 1/s at 60 ue): 10 s.
    result, _ = run(primary(amplitude_g), 10.0)
    return amplitudes(result, 8.0, 10.0, PRIMARY_HZ)


def ppf(seconds=4.0, **changes):
    # PPF closed loop: equivalent damping G w_i^2 / (2 zeta W) >> 1 1/s; 4 s covers its transient.
    parameters = {"law": "ppf", **{f"ppf.{k}": v for k, v in changes.items()}}
    result, cores = run(primary(), seconds, parameters)
    return amplitudes(result, seconds - 1.0, seconds, PRIMARY_HZ), result, cores
