"""Training and validation data of the neural-network study (ch. 4): records, input signals, regressors.

A :class:`TailRecord` is one tail's sampled run: the measured strain
``strain_ue[k]`` at t_k and the actuator command ``voltage_v[k]`` answering
that sample (held over [t_k, t_k+1)), the convention of every rig record of
the testbed (:class:`tail_model.simulation.SimulationResult`,
``tail_bags.reader.BagData``, the live collector's
``RunRecord``). :func:`records_from_run` takes any of them, so the training
code is the same for a ROS-free simulation and a recorded bag.

Emulator index convention (the dissertation's eqs 4.9-4.10 and Fig. 4.1,
re-derived for the rig's sample-and-hold): the emulator predicts the strain
sample y(k) from f(k), f(k-1), f(k-2), y(k-1), y(k-2), where **f(k) is the
voltage held over [t_(k-1), t_k)** -- the command that answered sample k-1,
the last input that acted before y(k) was measured. In record terms
``f(k) = voltage_v[k-1]``. The neurocontroller, fed y(k-1), y(k-2), computes
exactly that f(k) when it answers sample k-1.

Input signals (ROS-free controllers for :func:`tail_model.simulation.simulate`):

* :class:`UniformRandomInput` -- the training input: a combination of
  uniformly distributed random voltages in +/- amplitude, seeded, a new
  command at every 1 ms sample (ch. 4.4);
* :class:`ProportionalDerivativeInput` -- the validation input: a
  proportional-derivative law on the measured strain (ch. 4.5), a signal of
  different character that, as the dissertation notes, hardly changes the
  parametrically excited response.

:func:`simulated_run` runs one parametric-resonance record on the simulated
rig (a sine of the shaker at F, W; one tail plucked at 0.5 s so that the
trivial response is left; a per-tail input), the data path the experiment
preset records through the node graph.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Mapping

import numpy as np

from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters
from tail_controllers.neural_network import Scaling
from tail_excitation.programs import PluckEvent, sine_program
from tail_model.rig import RigConfig
from tail_model.simulation import SimulationResult, simulate

__all__ = [
    "TailRecord",
    "records_from_run",
    "UniformRandomInput",
    "ProportionalDerivativeInput",
    "simulated_run",
    "emulator_regressors",
    "data_scaling",
]


@dataclasses.dataclass(frozen=True)
class TailRecord:
    """One tail's sampled run (see the module docstring for the convention).

    Attributes
    ----------
    tail : 'right' or 'left'
    sample_rate_hz : sample rate of the record, Hz
    strain_ue : (n,) measured strain at t_k
    voltage_v : (n,) command answering sample k, held over [t_k, t_k+1)
    description : where the record comes from (kept in the weight file's metadata)
    """

    tail: str
    sample_rate_hz: float
    strain_ue: np.ndarray
    voltage_v: np.ndarray
    description: str = ""

    def __post_init__(self) -> None:
        if self.tail not in TAILS:
            raise ConfigError(f"record tail {self.tail!r} is unknown; accepted: {', '.join(TAILS)}")
        strain = np.asarray(self.strain_ue, dtype=float)
        voltage = np.asarray(self.voltage_v, dtype=float)
        if strain.ndim != 1 or strain.shape != voltage.shape:
            raise ConfigError(f"{self.tail} record: strain {strain.shape} and voltage {voltage.shape} must be two "
                              "equally long 1-D arrays")
        if len(strain) < 4:
            raise ConfigError(f"{self.tail} record has {len(strain)} samples; the emulator needs at least 4")
        for name, values in (("strain", strain), ("voltage", voltage)):
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                raise ConfigError(f"{self.tail} record: {name} sample {bad[0]} is {float(values[bad[0]])} (a missing "
                                  "command or a fault); records must be complete")
        object.__setattr__(self, "strain_ue", strain)
        object.__setattr__(self, "voltage_v", voltage)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return len(self.strain_ue)

    def window(self, start_s: float, stop_s: float | None = None) -> "TailRecord":
        """The samples from ``start_s`` (inclusive) to ``stop_s`` (exclusive; None = the end)."""
        start = int(round(start_s * self.sample_rate_hz))
        stop = None if stop_s is None else int(round(stop_s * self.sample_rate_hz))
        return dataclasses.replace(self, strain_ue=self.strain_ue[start:stop], voltage_v=self.voltage_v[start:stop],
                                   description=f"{self.description} [{start_s:g} s, "
                                               f"{'end' if stop_s is None else f'{stop_s:g} s'})")


def records_from_run(run, description: str = "", tails=TAILS) -> dict[str, TailRecord]:
    """Per-tail records of a rig run: a ``SimulationResult``, a ``BagData`` or a ``RunRecord``.

    The run must have uniformly spaced samples (its sample rate is read off
    the stamps) and a command for every sample.
    """
    t_s = np.asarray(run.t_s, dtype=float)
    if len(t_s) < 4:
        raise ConfigError(f"run has {len(t_s)} samples; a record needs at least 4")
    steps = np.diff(t_s)
    period = float(np.median(steps))
    if not period > 0 or np.max(np.abs(steps - period)) > 1e-6 * period:
        raise ConfigError("run samples are not uniformly spaced (a gap or a repeated stamp); records need every "
                          "sample")
    rate = round(1.0 / period, 6)
    return {tail: TailRecord(tail, rate, run.strain_ue[:, TAILS.index(tail)], run.voltage_v[:, TAILS.index(tail)],
                             description) for tail in tails}


class UniformRandomInput:
    """Training input: a combination of uniformly distributed random voltages, seeded.

    ``V(k) = (1 - h) A u_k + h A w_floor(k / hold)`` with u and w independent
    and uniform in [-1, 1]: a part drawn anew at every sample (white up to
    Nyquist) and a part held for ``hold_samples`` samples, which puts input
    power at the tails' 9 Hz, where the response to the input is resolved
    (white input alone spreads its power to 500 Hz, where the tail does not
    respond). ``|V| <= A``. Choice: h = 0.5 and a 25-sample hold (25 ms at
    1 kHz, power to about 20 Hz) by default; the dissertation only says "a
    combination of uniformly distributed random data".

    A controller for :func:`~tail_model.simulation.simulate` (``(t_s,
    strain_ue) -> voltage_v``); draws follow the call order, one per sample.
    """

    def __init__(self, amplitude_v: float, seed: int, hold_samples: int = 25, held_fraction: float = 0.5):
        if not amplitude_v > 0:
            raise ConfigError(f"random input amplitude_v = {amplitude_v!r} must be > 0")
        if not (isinstance(hold_samples, int) and hold_samples >= 1):
            raise ConfigError(f"random input hold_samples = {hold_samples!r} must be an integer >= 1")
        if not 0.0 <= held_fraction <= 1.0:
            raise ConfigError(f"random input held_fraction = {held_fraction!r} must be in [0, 1]")
        self.white_v = (1.0 - held_fraction) * float(amplitude_v)
        self.held_v = held_fraction * float(amplitude_v)
        self.hold_samples = hold_samples
        self._rng = np.random.default_rng(seed)
        self._k = 0
        self._held = 0.0

    def __call__(self, t_s: float, strain_ue: float) -> float:
        if self._k % self.hold_samples == 0:
            self._held = float(self._rng.uniform(-self.held_v, self.held_v))
        self._k += 1
        return self._held + float(self._rng.uniform(-self.white_v, self.white_v))


class ProportionalDerivativeInput:
    """Validation input: ``V = -(kp y_k + kd (y_k - y_(k-1)) / T)``, clipped to +/- limit_v.

    The derivative is the backward difference of the measured strain over the
    sample period T (the first sample uses zero rate).
    """

    def __init__(self, kp_v_per_ue: float, kd_v_s_per_ue: float, sample_rate_hz: float, limit_v: float):
        self.kp = float(kp_v_per_ue)
        self.kd = float(kd_v_s_per_ue)
        self.rate = float(sample_rate_hz)
        self.limit_v = float(limit_v)
        self._previous: float | None = None

    def __call__(self, t_s: float, strain_ue: float) -> float:
        previous = strain_ue if self._previous is None else self._previous
        self._previous = strain_ue
        v = -(self.kp * strain_ue + self.kd * (strain_ue - previous) * self.rate)
        return float(min(self.limit_v, max(-self.limit_v, v)))


def simulated_run(plant: PlantParameters, rig: RigConfig, amplitude_g: float, frequency_hz: float,
                  duration_s: float, inputs: Mapping[str, Callable[[float, float], float]],
                  pluck_tail: str = "right", pluck_strain_ue: float = 5.0) -> SimulationResult:
    """One parametric-resonance run on the simulated rig: shaker sine, pluck at 0.5 s, per-tail inputs.

    Raises :class:`ConfigError` if a tail escapes (the record would end early).
    """
    program = sine_program(amplitude_g, frequency_hz, 0.0, plucks=(PluckEvent(0.5, pluck_tail, pluck_strain_ue),))
    result = simulate(plant, rig, program, duration_s, dict(inputs))
    if result.fault is not None:
        raise ConfigError(f"simulated run at {amplitude_g:g} g, {frequency_hz:g} Hz stopped: {result.fault}")
    return result


def emulator_regressors(record: TailRecord, scaling: Scaling) -> tuple[np.ndarray, np.ndarray]:
    """Scaled emulator inputs and targets of a record.

    Returns ``x`` (m, 5) with columns f(k), f(k-1), f(k-2), y(k-1), y(k-2)
    and ``target`` (m,) = y(k), for every k = 3 .. n-1 (f(k) = voltage_v[k-1]).
    """
    y = record.strain_ue / scaling.strain_scale_ue
    f = record.voltage_v / scaling.voltage_scale_v
    k = np.arange(3, record.n_samples)
    x = np.column_stack([f[k - 1], f[k - 2], f[k - 3], y[k - 1], y[k - 2]])
    return x, y[k]


def data_scaling(records) -> Scaling:
    """The dissertation's scaling: the largest |strain| and |voltage| over the records map to 1."""
    records = list(records)
    strain = max(float(np.max(np.abs(r.strain_ue))) for r in records)
    voltage = max(float(np.max(np.abs(r.voltage_v))) for r in records)
    if not (strain > 0 and voltage > 0):
        raise ConfigError("training records have zero strain or zero voltage: nothing to scale by")
    return Scaling(strain, voltage)
