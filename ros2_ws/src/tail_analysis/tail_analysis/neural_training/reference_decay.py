"""The oscillator reference's acceptance measure: whether a tail's decay follows the reference model's envelope.

Protocol (ROS-free, on the true plant through :func:`tail_model.simulation.simulate`):

1. The rig runs with the shaker at ``amplitude_g`` (18 Hz) or off; the
   right tail is plucked to ``pluck_ue`` at 1.0 s, the left at 2.0 s.
2. Each tail's controller core runs its law from the start with its output
   off, and a controller event of the program switches it on
   ``switch_on_delay_s`` (0.1 s) after its pluck (the caller's cores have no
   ramp: ``transfer_time_s`` 0). Why not from the pluck: a pluck is a step
   in the measured strain, so any law on y(k-1) - y(k-2) answers it with a
   full-scale command for a few ms (even an ideal velocity law falls 60-70 %
   below the reference at 20 ms that way); 0.1 s later the tail oscillates
   freely at about ``pluck_ue``.
3. The envelope of the tail's true strain (the running maximum of |u| from
   each instant on) is compared with the envelope of the reference
   oscillator's free response from the same true state (u, u') at switch-on:
   ``r = exp(-zeta w t) (u cos w_d t + (u' + zeta w u) / w_d sin w_d t)``,
   w the tail's natural frequency, zeta 0.707.

Why 3 ue: a 0.707 decay of an amplitude A at 9 Hz asks about 4.7e3 A ue/s^2
of the PZT, which gives about 2e4 ue/s^2, so only below about 4 ue can any
law follow the reference. The comparison uses the instants where the
reference envelope exceeds ``floor_ue`` (0.5 ue, 2.5 times the controlled
tail's noise-driven residual of about 0.2 ue); below that the envelope
measures the sensor noise the law feeds back, not the decay.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Mapping

import numpy as np

from tail_common.parameters import TAILS, PlantParameters
from tail_excitation.programs import ControllerEvent, PluckEvent, sine_program
from tail_model.rig import RigConfig
from tail_model.simulation import simulate

__all__ = ["oscillator_free_response", "running_max", "DecayComparison", "reference_decay"]

#: Program times of the plucks (s), right then left.
PLUCK_AT_S = {"right": 1.0, "left": 2.0}


def oscillator_free_response(strain_ue: float, rate_ue_per_s: float, natural_frequency_hz: float,
                             damping_ratio: float, t_s: np.ndarray) -> np.ndarray:
    """Free response (ue) of ``r'' + 2 zeta w r' + w^2 r = 0`` from r(0) = ``strain_ue``, r'(0) = ``rate_ue_per_s``."""
    w = 2.0 * math.pi * natural_frequency_hz
    wd = w * math.sqrt(1.0 - damping_ratio * damping_ratio)
    t_s = np.asarray(t_s, float)
    return np.exp(-damping_ratio * w * t_s) * (strain_ue * np.cos(wd * t_s)
                                               + (rate_ue_per_s + damping_ratio * w * strain_ue) / wd
                                               * np.sin(wd * t_s))


def running_max(x: np.ndarray) -> np.ndarray:
    """Envelope of a decay: the largest |x| from each instant on."""
    return np.maximum.accumulate(np.abs(np.asarray(x, float))[::-1])[::-1]


@dataclasses.dataclass(frozen=True)
class DecayComparison:
    """One tail's decay after switch-on against the reference's, at ``t_ms`` after switch-on."""

    tail: str
    start_amplitude_ue: float
    t_ms: np.ndarray
    envelope_ue: np.ndarray
    reference_ue: np.ndarray
    compared: np.ndarray  # instants where the reference envelope is above the floor
    peak_voltage_v: float
    residual_ue: float  # largest |measured strain| 0.2-0.3 s after switch-on

    @property
    def errors(self) -> np.ndarray:
        """envelope / reference - 1 at the compared instants."""
        return self.envelope_ue[self.compared] / self.reference_ue[self.compared] - 1.0

    @property
    def worst_error(self) -> float:
        return float(np.max(np.abs(self.errors)))


def reference_decay(plant: PlantParameters, rig: RigConfig, make_cores: Callable[[], Mapping[str, object]],
                    damping_ratio: float, amplitude_g: float = 3.0, pluck_ue: float = 3.0,
                    switch_on_delay_s: float = 0.1, t_ms=(0, 10, 20, 30, 40, 50),
                    floor_ue: float = 0.5) -> dict[str, DecayComparison]:
    """Run the protocol (module docstring) with the cores ``make_cores()`` returns (output off, no ramp)."""
    switch_on = {t: PLUCK_AT_S[t] + switch_on_delay_s for t in TAILS}
    events = (tuple(PluckEvent(PLUCK_AT_S[t], t, pluck_ue) for t in TAILS)
              + tuple(ControllerEvent(switch_on[t], t, enabled=True) for t in TAILS))
    program = dataclasses.replace(sine_program(amplitude_g, 18.0), events=events)
    duration = max(switch_on.values()) + 0.3
    result = simulate(plant, rig, program, duration, dict(make_cores()))
    if result.fault is not None:
        raise RuntimeError(f"reference-decay run faulted: {result.fault}")
    rate = rig.sample_rate_hz
    t_ms = np.asarray(t_ms, int)
    n = int(round(0.2 * rate))
    idx = np.round(t_ms * 1e-3 * rate).astype(int)
    out = {}
    for i, tail in enumerate(TAILS):
        k0 = int(round(switch_on[tail] * rate))
        u, v = result.state[k0:k0 + n, 2 * i], result.state[k0:k0 + n, 2 * i + 1]
        w = 2.0 * math.pi * plant.tail(tail).natural_frequency_hz
        reference = running_max(oscillator_free_response(u[0], v[0], plant.tail(tail).natural_frequency_hz,
                                                         damping_ratio, np.arange(n) / rate))[idx]
        out[tail] = DecayComparison(tail, float(math.hypot(u[0], v[0] / w)), t_ms, running_max(u)[idx], reference,
                                    reference > floor_ue, float(np.max(np.abs(result.voltage_v[k0:k0 + n, i]))),
                                    float(np.max(np.abs(result.strain_ue[k0 + n:k0 + int(0.3 * rate), i]))))
    return out
