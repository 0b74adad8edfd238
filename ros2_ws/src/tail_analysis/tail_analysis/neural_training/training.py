"""Training of chapter 4's networks: the emulator by backpropagation, the neurocontroller through it by BPTT.

Emulator (one per tail, ch. 4.4), from records of the tail's measured strain
and actuator voltage (:mod:`tail_analysis.neural_training.data`):

1. **Scaling**: the largest |strain| and |voltage| of the records map to 1
   (the dissertation's "largest element" scaling).
2. **Initial weights**: the least-squares linear model
   ``y(k) = c . [f(k), f(k-1), f(k-2), y(k-1), y(k-2), 1]`` of the
   steady-state part, embedded in hidden unit 1 (input weights ``eps c / |c|``
   with eps = 1e-3, output weight ``|c| / eps``: tanh is linear to 1e-7
   there); the other units get seeded strain weights uniform in +/- 0.1, zero
   voltage weights and zero output weights.
3. **Parallel-mode training** (free-run error, ch. 4.5's criterion) by
   Levenberg-Marquardt, the Jacobian by dynamic backpropagation through the
   emulator's own recurrence (:func:`~tail_controllers.neuro_models.emulator_free_run`),
   over seeded windows of the records: steady-state windows (``steady_window_s``
   from ``steady_after_s`` on) and short windows of the growth (before the
   running envelope reaches ``growth_fraction`` of the record's largest
   strain). Each window's error is divided by its rms strain, so small and
   large responses count alike.

   Why the growth windows reach 97 % of the steady amplitude: the approach
   to the limit cycle is where the emulator learns how strongly the
   amplitude is restored. With windows ending at 30 % (the earlier
   default) the free run under the proportional-derivative validation
   input lost 15-20 % of its amplitude in 2 s (12 / 13 % of the strain
   range, right / left), at 90 % 9.0 / 10.7 %, at 97 % within the 10 %
   (README, Neural-network control); longer (0.4 s) windows or 50
   iterations did not help (15 %, 10.7 %).

   The voltage weights stay at their least-squares values while the strain
   weights and biases are trained. Why: the response depends on the phase of
   the shaker, which no emulator input carries; trained freely, the voltage
   weights pick up that unmodelled part (spurious input sensitivity: with
   them free, the free run under a proportional-derivative input was off by
   20-110 % of the strain range in 6 of 8 seeded trials, against 10-13 % held;
   README, Neural-network control). The least-squares fit is where the
   input's small effect is resolved best.

   **Decay windows** (``decay_windows`` of ``decay_window_s`` from
   ``decay_after_s`` on) come from small-amplitude records of the tail with
   the shaker off (plucked to 3 ue, +/- 50 V random input): the 3.5 g
   records show the tail only phase-locked to the shaker, and an emulator
   trained on them alone had a small-signal model (its linearisation at
   rest) far from the tail's -- the left one rang at 8.83 Hz, the left-
   dominant coupled mode is at 9.09 Hz -- and the best linear law through it
   was twice the gain the true plant needs (the oscillator reference's decay
   came out 40 % too fast). With 16 decay windows the best linear law through
   the emulators is 1.18-1.32 times the ideal velocity feedback over seeds
   0-4, both tails (on the true plant a hand-set law at 1.24 times follows
   the reference), at the price of a more seed-sensitive free run under
   the 3.5 g validation input (9.7-13.4 % of the range over seeds 0-4,
   against 8 % without); 8 windows left it erratic (1.25-15 times in four
   trials).

4. **Restarts**: ``restarts`` trainings from seeds ``seed``, ``seed + 1``,
   ...; the one with the smallest free-run error on the validation record
   is kept (the smallest training residual when there is none). The
   selection uses the validation record, so its figure is optimistic: on
   two held-out proportional-derivative runs (other noise and pluck) the
   kept emulators' errors were within 0.4 % of the range of it (README).

Why not the series-parallel (one-step) training alone: its one-step error is
at the noise level (0.04 ue) but its free run drifts off in a second -- a
one-step map fitted to a phase-locked oscillation is neutrally stable in
amplitude, and 1e-3 in its period is 10 % of the range over 2 s.

Neurocontroller (ch. 4.6): the closed loop of controller and frozen emulator
is run from initial states taken from the records (the measured
y(k0-1), y(k0-2) and the recorded f(k0-1), f(k0-2)) for ``horizon_s``; the
cost is the squared difference between the emulator's strain and the
reference model's response from the same state, each trajectory weighted by
1 / A^2 (A = the largest |strain| of the response period before k0, at least
``amplitude_floor_ue``); its gradient w.r.t. the controller weights is
backpropagated through time through the emulator
(:func:`closed_loop_cost`), and minimised by L-BFGS (scipy). Only the
controller weights change. The cost also weighs the mean square of the
(scaled) command by ``effort_weight`` (0.01). Measured with an earlier
emulator (growth windows to 30 %): without it the zero-reference networks
were nearly bang-bang (163 / 160 V rms at rest, 1.2 / 1.4 ue limit cycles);
with 0.01 51 / 103 V rms and 0.7 / 1.1 ue; with 0.05 the
oscillator-reference networks gave up the 3 g suppression (94 / 98 % of
open loop). How much a trained network chatters depends on the local
minimum: with the shipped emulators and free biases, 0.01 left the left
zero-reference network in a 10 ue limit cycle at 196 V rms, 0.03 the right
one at 166 V rms.

**Free-oscillation initial states** (``initial_state_source``
``free_oscillation``, the oscillator reference's setting): trajectories
start from free oscillations of 0.5-3.5 ue (random phase, no previous
command) instead of states of the 3.5 g records, with a 0.1 s horizon and
the best linear law as the start (``linear_start``). A 0.707 decay of an
amplitude A at 9 Hz needs about 4.7e3 A ue/s^2 from the PZT, which gives
2e4 ue/s^2: only below about 4 ue can the tail follow the reference at all.
From the records' 100-540 ue states the cost asks for the impossible and
the trained networks were nearly bang-bang (188 V rms at rest, a 6.5 ue
limit cycle on the right tail). From states inside the authority the
network stays at the linear law (L-BFGS stops after one iteration, the
cost unchanged to 1e-12) and still suppresses the 3 g resonance (README).

The network is **odd** by default (``odd``: its biases held at zero, so
C(-y) = -C(y) and C(0) = 0): the plant is odd in the strain (its damping,
stiffness and parametric terms all change sign with u), so the ideal law
is too, and a free bias gave the networks an offset around which they
chattered (with free biases the left zero-reference network held the tail
at rest in a 10 ue limit cycle; odd, 1 ue).

Everything random is drawn from seeded generators; the same records and
settings give the same weights bit for bit (single-threaded BLAS assumed for
bit-identity across processes; within one process it holds regardless).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Iterable, Sequence

import numpy as np
from scipy import optimize

from tail_common.config import param, validate
from tail_common.errors import ConfigError
from tail_controllers.neural_network import Scaling
from tail_controllers.neuro_models import (
    CONTROLLER_NETWORK,
    EMULATOR_NETWORK,
    Emulator,
    Neurocontroller,
    ReferenceModel,
    emulator_free_run,
)

from .data import TailRecord, data_scaling, emulator_regressors

__all__ = [
    "EmulatorSettings",
    "NeurocontrollerTrainingSettings",
    "levenberg_marquardt",
    "linear_model",
    "linear_initial_parameters",
    "EmulatorFit",
    "train_emulator",
    "emulator_errors",
    "InitialStates",
    "initial_states",
    "free_oscillation_states",
    "closed_loop_cost",
    "closed_loop_response",
    "ControllerFit",
    "train_controller",
]

#: Scale of the linear unit's input weights in the initial emulator (tanh is linear to eps^2 / 3).
LINEAR_UNIT_EPS = 1.0e-3


@dataclasses.dataclass(frozen=True)
class EmulatorSettings:
    """How the emulator is trained (module docstring)."""

    seed: int = param(0, description="seed of the initial weights and of the training windows", ge=0)
    steady_after_s: float = param(6.0, description="steady-state windows start this long into each record",
                                  unit="s", ge=0.0)
    steady_windows: int = param(30, description="number of steady-state windows", ge=0)
    steady_window_s: float = param(2.0, description="length of a steady-state window (free-run horizon)", unit="s",
                                   gt=0.0)
    growth_windows: int = param(40, description="number of windows of the early growth", ge=0)
    growth_window_s: float = param(0.2, description="length of a growth window", unit="s", gt=0.0)
    growth_start_fraction: float = param(0.01, description="growth windows start once the envelope exceeds this "
                                         "fraction of the record's largest strain", gt=0.0, lt=1.0)
    growth_fraction: float = param(0.97, description="growth windows end before the envelope exceeds this fraction",
                                   gt=0.0, le=1.0)
    iterations: int = param(25, description="Levenberg-Marquardt iterations", ge=0)
    decay_windows: int = param(16, description="number of windows of the small-amplitude decay records", ge=0)
    decay_window_s: float = param(0.2, description="length of a decay window", unit="s", gt=0.0)
    decay_after_s: float = param(0.6, description="decay windows start this long into each decay record (after "
                                 "the pluck)", unit="s", ge=0.0)
    restarts: int = param(4, description="trainings from seeds seed, seed + 1, ...; the one with the smallest "
                          "free-run validation error is kept", ge=1)

    def __post_init__(self) -> None:
        validate(self)
        if not self.growth_start_fraction < self.growth_fraction:
            raise ConfigError(f"emulator growth_start_fraction = {self.growth_start_fraction:g} must be below "
                              f"growth_fraction = {self.growth_fraction:g}")


@dataclasses.dataclass(frozen=True)
class NeurocontrollerTrainingSettings:
    """How a neurocontroller is trained through the frozen emulator (module docstring)."""

    seed: int = param(0, description="seed of the initial weights and of the initial states", ge=0)
    horizon_s: float = param(0.15, description="backpropagation-through-time horizon", unit="s", gt=0.0)
    initial_states: int = param(256, description="closed-loop trajectories per cost evaluation", ge=1)
    start_after_s: float = param(0.8, description="initial states are drawn from this long into each record on",
                                 unit="s", ge=0.0)
    amplitude_floor_ue: float = param(1.0, description="smallest amplitude A in a trajectory's weight 1/A^2",
                                      unit="ue", gt=0.0)
    iterations: int = param(150, description="L-BFGS iterations", ge=0)
    effort_weight: float = param(0.01, description="weight lambda of the command's mean square (scaled) in the cost",
                                 ge=0.0)
    odd: bool = param(True, description="odd network C(-y) = -C(y): its biases held at zero")
    initial_state_source: str = param("records", description="where the closed-loop trajectories start: states of "
                                      "the records, or free oscillations inside the actuator's authority",
                                      choices=("records", "free_oscillation"))
    free_oscillation_min_ue: float = param(0.5, description="smallest amplitude of a free-oscillation initial state",
                                           unit="ue", gt=0.0)
    free_oscillation_max_ue: float = param(3.5, description="largest amplitude of a free-oscillation initial state",
                                           unit="ue", gt=0.0)
    linear_start: bool = param(False, description="start from the best linear law on y(k-1), y(k-2) through the "
                               "emulator (in hidden unit 1) instead of random weights")

    def __post_init__(self) -> None:
        validate(self)
        if not self.free_oscillation_min_ue < self.free_oscillation_max_ue:
            raise ConfigError(f"controller free_oscillation_min_ue = {self.free_oscillation_min_ue:g} must be below "
                              f"free_oscillation_max_ue = {self.free_oscillation_max_ue:g}")


# -- optimisation ------------------------------------------------------------------------------
def levenberg_marquardt(residuals: Callable[[np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]],
                        theta: np.ndarray, iterations: int, free: np.ndarray | None = None,
                        damping: float = 1e-3) -> tuple[np.ndarray, list[float]]:
    """Minimise ``|e(theta)|^2`` by Levenberg-Marquardt (Marquardt's diagonal scaling).

    ``residuals(theta, with_jacobian)`` returns ``e`` (m,) and, when asked,
    ``J = de/dtheta`` (m, p). ``free`` (p,) bool selects the trained
    parameters (the others are held). Returns the parameters and the rms
    residual after each accepted step (first entry: the start). Stops early
    when no step decreases the cost.
    """
    theta = np.array(theta, dtype=float)
    free = np.ones(theta.shape, bool) if free is None else np.asarray(free, bool)
    e, jac = residuals(theta, True)
    cost = float(e @ e)
    history = [math.sqrt(cost / len(e))]
    for _ in range(iterations):
        j = jac[:, free]
        gradient = j.T @ e
        hessian = j.T @ j
        scale = np.diag(hessian) + 1e-12
        while damping < 1e10:
            step = np.linalg.solve(hessian + damping * np.diag(scale), -gradient)
            trial = theta.copy()
            trial[free] += step
            e_trial, _ = residuals(trial, False)
            cost_trial = float(e_trial @ e_trial)
            if math.isfinite(cost_trial) and cost_trial < cost:
                theta, damping = trial, max(damping / 10.0, 1e-15)
                break
            damping *= 10.0
        else:
            break
        e, jac = residuals(theta, True)
        cost = float(e @ e)
        history.append(math.sqrt(cost / len(e)))
    return theta, history


# -- emulator ------------------------------------------------------------------------------------
def linear_model(records: Sequence[TailRecord], scaling: Scaling, after_s: float) -> np.ndarray:
    """Least-squares coefficients c (6,) of ``y(k) = c . [f(k), f(k-1), f(k-2), y(k-1), y(k-2), 1]`` (scaled)."""
    parts = [emulator_regressors(r.window(after_s), scaling) for r in records
             if r.n_samples > after_s * r.sample_rate_hz + 4]
    if not parts:
        raise ConfigError(f"no record is longer than steady_after_s = {after_s:g} s; shorten it or record longer")
    x = np.concatenate([p[0] for p in parts])
    target = np.concatenate([p[1] for p in parts])
    design = np.column_stack([x, np.ones(len(x))])
    coefficients, *_ = np.linalg.lstsq(design, target, rcond=None)
    return coefficients


def linear_initial_parameters(coefficients: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Emulator weights that reproduce the linear model in hidden unit 1 (module docstring, step 2)."""
    w1, b1, w2, b2 = (np.zeros(s) for s in EMULATOR_NETWORK.shapes)
    w1[:, 3:] = rng.uniform(-0.1, 0.1, size=(EMULATOR_NETWORK.n_hidden, 2))
    norm = float(np.linalg.norm(coefficients[:5]))
    w1[0] = LINEAR_UNIT_EPS * coefficients[:5] / norm
    w2[0, 0] = norm / LINEAR_UNIT_EPS
    b2[0] = coefficients[5]
    return np.concatenate([w1.ravel(), b1, w2.ravel(), b2])


def _biases(network) -> np.ndarray:
    """Mask of a network's biases b1, b2 in theta."""
    mask = np.zeros(network.n_parameters, bool)
    start = 0
    for i, shape in enumerate(network.shapes):
        size = int(np.prod(shape))
        mask[start:start + size] = i % 2 == 1
        start += size
    return mask


def _voltage_weights() -> np.ndarray:
    """Mask of the emulator's voltage-input weights in theta."""
    mask = np.zeros(EMULATOR_NETWORK.n_parameters, bool)
    w1 = mask[:EMULATOR_NETWORK.n_hidden * EMULATOR_NETWORK.n_inputs].reshape(EMULATOR_NETWORK.n_hidden,
                                                                              EMULATOR_NETWORK.n_inputs)
    w1[:, 0:3] = True
    return mask


def _envelope(strain_ue: np.ndarray) -> np.ndarray:
    return np.maximum.accumulate(np.abs(strain_ue))


def _windows(records: Sequence[TailRecord], scaling: Scaling, settings: EmulatorSettings,
             rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """Seeded training windows: (y, f) arrays (count, n + 3) in network units and n, per kind."""
    groups = []
    for count, length_s, kind in ((settings.steady_windows, settings.steady_window_s, "steady"),
                                  (settings.growth_windows, settings.growth_window_s, "growth")):
        if count == 0:
            continue
        n = int(round(length_s * records[0].sample_rate_hz))
        spans = []
        for r in records:
            if kind == "steady":
                first, last = int(round(settings.steady_after_s * r.sample_rate_hz)), r.n_samples - n - 3
            else:
                env = _envelope(r.strain_ue)
                first = int(np.argmax(env > settings.growth_start_fraction * env[-1]))
                last = int(np.argmax(env > settings.growth_fraction * env[-1])) - n - 3
            if last > first:
                spans.append((r, max(first, 0), last))
        if not spans:
            raise ConfigError(f"no record has room for a {kind} window of {length_s:g} s; record longer or change "
                              "the emulator settings")
        starts = []
        for _ in range(count):
            r, first, last = spans[int(rng.integers(len(spans)))]
            starts.append((r, int(rng.integers(first, last + 1))))
        groups.append(_cut(starts, n, scaling))
    return groups


def _cut(starts: Sequence[tuple[TailRecord, int]], n: int, scaling: Scaling) -> tuple[np.ndarray, np.ndarray, int]:
    """Windows of n + 3 samples from (record, start) pairs: (y, f) in network units and n."""
    ys = [r.strain_ue[start:start + n + 3] / scaling.strain_scale_ue for r, start in starts]
    fs = [r.voltage_v[start:start + n + 3] / scaling.voltage_scale_v for r, start in starts]
    return np.array(ys), np.array(fs), n


def _free_run_residuals(theta_groups: list[tuple[np.ndarray, np.ndarray, int]]):
    def residuals(theta: np.ndarray, with_jacobian: bool):
        errors, jacobians = [], []
        for y, f, n in theta_groups:
            out, sens = emulator_free_run(theta, y, f, n, with_jacobian)
            target = y[:, 3:3 + n]
            weight = 1.0 / (np.sqrt(np.mean(target * target, axis=1)) * math.sqrt(n))
            errors.append(((out - target) * weight[:, None]).ravel())
            if with_jacobian:
                jacobians.append((sens * weight[:, None, None]).reshape(-1, EMULATOR_NETWORK.n_parameters))
        return np.concatenate(errors), (np.concatenate(jacobians) if with_jacobian else None)

    return residuals


def _decay_windows(records: Sequence[TailRecord], scaling: Scaling, settings: EmulatorSettings,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, int]:
    """Seeded windows of the small-amplitude decay records (module docstring), like :func:`_windows`."""
    n = int(round(settings.decay_window_s * records[0].sample_rate_hz))
    first = int(round(settings.decay_after_s * records[0].sample_rate_hz))
    if any(r.n_samples - n - 3 <= first for r in records):
        raise ConfigError(f"a decay record is too short for a {settings.decay_window_s:g} s window from "
                          f"{settings.decay_after_s:g} s on; record longer or change the emulator settings")
    starts = []
    for _ in range(settings.decay_windows):
        r = records[int(rng.integers(len(records)))]
        starts.append((r, int(rng.integers(first, r.n_samples - n - 3))))
    return _cut(starts, n, scaling)


@dataclasses.dataclass(frozen=True)
class EmulatorFit:
    """A trained emulator and how it got there.

    ``restart_errors``: (seed, final rms training residual, free-run
    validation error or None) of every restart; ``seed`` the kept one's.
    """

    emulator: Emulator
    linear_coefficients: np.ndarray
    history: tuple[float, ...]
    settings: EmulatorSettings
    seed: int = 0
    restart_errors: tuple[tuple[int, float, float | None], ...] = ()


def train_emulator(records: Sequence[TailRecord], settings: EmulatorSettings,
                   scaling: Scaling | None = None, decay_records: Sequence[TailRecord] = (),
                   validation_error: Callable[[Emulator], float] | None = None) -> EmulatorFit:
    """Train one tail's emulator on its records (module docstring); ``scaling`` defaults to the data's.

    ``decay_records``: small-amplitude records of the same tail (no shaker,
    plucked), which give ``settings.decay_windows`` windows of their own;
    they take no part in the scaling, the linear start or the steady and
    growth windows. ``settings.restarts`` trainings from consecutive seeds;
    with ``validation_error`` (an emulator's error on validation data, e.g.
    its free-run error from :func:`emulator_errors`) the one with the
    smallest is kept, else the one with the smallest training residual.
    """
    records, decay_records = list(records), list(decay_records)
    _check_records(records + decay_records)
    scaling = scaling or data_scaling(records)
    coefficients = linear_model(records, scaling, settings.steady_after_s)
    fits, summary = [], []
    for seed in range(settings.seed, settings.seed + settings.restarts):
        rng = np.random.default_rng(seed)
        theta = linear_initial_parameters(coefficients, rng)
        groups = _windows(records, scaling, settings, rng)
        if decay_records and settings.decay_windows:
            groups.append(_decay_windows(decay_records, scaling, settings, rng))
        theta, history = levenberg_marquardt(_free_run_residuals(groups), theta, settings.iterations,
                                             free=~_voltage_weights())
        emulator = Emulator(theta, scaling)
        error = float(validation_error(emulator)) if validation_error is not None else None
        fits.append((emulator, history, seed))
        summary.append((seed, float(history[-1]), error))
    best = min(range(len(fits)), key=lambda i: summary[i][2] if validation_error is not None else summary[i][1])
    emulator, history, seed = fits[best]
    return EmulatorFit(emulator, coefficients, tuple(history), settings, seed, tuple(summary))


def emulator_errors(emulator: Emulator, record: TailRecord, after_s: float = 1.0,
                    free_run_starts_s: Sequence[float] = (8.0, 12.0),
                    free_run_s: float = 2.0) -> tuple[float, float]:
    """Prediction errors of ``emulator`` on a validation record, as fractions of its strain range.

    Returns the largest one-step error over the record from ``after_s`` on
    (skipping the pluck, which no input carries) and the largest free-run
    error over ``free_run_s`` from each of ``free_run_starts_s``, both
    divided by the record's peak-to-peak strain from ``after_s`` on.
    """
    first = int(round(after_s * record.sample_rate_hz))
    n = int(round(free_run_s * record.sample_rate_hz))
    y = record.strain_ue
    strain_range = float(np.ptp(y[first:]))
    one_step = emulator.one_step(y, record.voltage_v)[max(first - 3, 0):] - y[max(first, 3):]
    free = []
    for start_s in free_run_starts_s:
        k0 = int(round(start_s * record.sample_rate_hz))
        free.append(np.max(np.abs(emulator.free_run(y, record.voltage_v, k0, n) - y[k0:k0 + n])))
    return float(np.max(np.abs(one_step))) / strain_range, float(max(free)) / strain_range


def _check_records(records: Sequence[TailRecord]) -> None:
    if not records:
        raise ConfigError("no training records given")
    tails = {r.tail for r in records}
    rates = {r.sample_rate_hz for r in records}
    if len(tails) != 1:
        raise ConfigError(f"training records mix tails {sorted(tails)}; train each tail on its own records")
    if len(rates) != 1:
        raise ConfigError(f"training records mix sample rates {sorted(rates)} Hz; the networks are per sample rate")


# -- neurocontroller -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class InitialStates:
    """Closed-loop starting points in network units: y (B, 2) = y(k0-1), y(k0-2); f (B, 2) = f(k0-1), f(k0-2)."""

    y: np.ndarray
    f: np.ndarray
    weight: np.ndarray


def initial_states(records: Sequence[TailRecord], scaling: Scaling, settings: NeurocontrollerTrainingSettings,
                   period_samples: int, rng: np.random.Generator) -> InitialStates:
    """Seeded initial states from the records, each weighted 1/A^2 (module docstring)."""
    spans = [(r, max(int(round(settings.start_after_s * r.sample_rate_hz)), period_samples, 3), r.n_samples - 1)
             for r in records]
    spans = [s for s in spans if s[2] > s[1]]
    if not spans:
        raise ConfigError(f"no record is longer than start_after_s = {settings.start_after_s:g} s")
    y, f, weight = [], [], []
    for _ in range(settings.initial_states):
        r, first, last = spans[int(rng.integers(len(spans)))]
        k0 = int(rng.integers(first, last + 1))
        amplitude = max(float(np.max(np.abs(r.strain_ue[k0 - period_samples:k0]))), settings.amplitude_floor_ue)
        y.append((r.strain_ue[k0 - 1], r.strain_ue[k0 - 2]))
        f.append((r.voltage_v[k0 - 2], r.voltage_v[k0 - 3]))  # f(k) is voltage_v[k - 1]
        weight.append((scaling.strain_scale_ue / amplitude) ** 2)
    return InitialStates(np.array(y) / scaling.strain_scale_ue, np.array(f) / scaling.voltage_scale_v,
                         np.array(weight))


def free_oscillation_states(scaling: Scaling, natural_frequency_hz: float, sample_rate_hz: float,
                            settings: NeurocontrollerTrainingSettings, rng: np.random.Generator) -> InitialStates:
    """Seeded free-oscillation initial states (module docstring), each weighted 1/A^2.

    y(k0-1) = A cos(phi), y(k0-2) = A cos(phi - w T), A uniform in
    [free_oscillation_min_ue, free_oscillation_max_ue], phi uniform, the
    previous commands zero (the law is switched on at k0).
    """
    n = settings.initial_states
    w_t = 2.0 * math.pi * natural_frequency_hz / sample_rate_hz
    amplitude = rng.uniform(settings.free_oscillation_min_ue, settings.free_oscillation_max_ue, n)
    phase = rng.uniform(0.0, 2.0 * math.pi, n)
    y = np.column_stack([amplitude * np.cos(phase), amplitude * np.cos(phase - w_t)]) / scaling.strain_scale_ue
    return InitialStates(y, np.zeros((n, 2)), (scaling.strain_scale_ue / amplitude) ** 2)


def _linear_start(cost: Callable[[np.ndarray], float], emulator: Emulator, reference: ReferenceModel,
                  rng: np.random.Generator) -> np.ndarray:
    """Controller weights that carry the best linear law ``f = p1 y(k-1) + p2 y(k-2)`` (network units).

    The law sits in hidden unit 1 as the emulator's linear start does
    (input weights eps p, output weight 1 / eps); the other units get seeded
    input weights uniform in +/- 0.1 and zero output weights. The two gains
    are found by Nelder-Mead on the closed-loop cost, started from the
    velocity feedback on y(k-1) - y(k-2) that gives the emulator's
    small-signal model (its voltage gain, the sum of its linearised
    voltage weights) the reference's damping 2 zeta w.
    """
    w1, b1, w2, b2 = (np.zeros(shape) for shape in CONTROLLER_NETWORK.shapes)
    w2[0, 0] = 1.0 / LINEAR_UNIT_EPS

    def law(p):
        w1[0] = LINEAR_UNIT_EPS * np.asarray(p)
        return np.concatenate([w1.ravel(), b1, w2.ravel(), b2])

    voltage_gain = float(np.sum(emulator.input_gains()[:3]))  # scaled strain per scaled voltage per sample
    rate = reference.sample_rate_hz
    c = 2.0 * reference.damping_ratio * 2.0 * math.pi * reference.natural_frequency_hz / (voltage_gain * rate)
    best = optimize.minimize(lambda p: cost(law(p)), [-c, c], method="Nelder-Mead",
                             options={"xatol": 1e-6 * c, "fatol": 1e-12})
    theta = law(best.x)
    n_inputs = CONTROLLER_NETWORK.n_hidden * CONTROLLER_NETWORK.n_inputs
    theta[2:n_inputs] = rng.uniform(-0.1, 0.1, n_inputs - 2)
    return theta


def closed_loop_response(theta_c: np.ndarray, theta_e: np.ndarray, states: InitialStates,
                         n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Strain (B, n) and controller output (B, n) of controller + emulator from ``states`` (network units)."""
    return _rollout(theta_c, theta_e, states, n_steps)[:2]


def _rollout(theta_c, theta_e, states: InitialStates, n_steps: int):
    batch = len(states.y)
    y1, y2 = states.y[:, 0].copy(), states.y[:, 1].copy()
    f1, f2 = states.f[:, 0].copy(), states.f[:, 1].copy()
    ys, fs, tape = np.empty((batch, n_steps)), np.empty((batch, n_steps)), []
    for j in range(n_steps):
        xc = np.column_stack([y1, y2])
        yc, hc = CONTROLLER_NETWORK.forward(theta_c, xc)
        fk = yc[:, 0]
        xe = np.column_stack([fk, f1, f2, y1, y2])
        ye, he = EMULATOR_NETWORK.forward(theta_e, xe)
        yk = ye[:, 0]
        tape.append((xc, yc, hc, xe, ye, he))
        ys[:, j], fs[:, j] = yk, fk
        y1, y2, f1, f2 = yk, y1, fk, f1
    return ys, fs, tape


def closed_loop_cost(theta_c: np.ndarray, theta_e: np.ndarray, states: InitialStates,
                     reference: np.ndarray, effort_weight: float = 0.0) -> tuple[float, np.ndarray]:
    """Cost and its gradient w.r.t. the controller weights, by backpropagation through time.

    Cost ``J = mean_b,j [w_b (y_bj - r_bj)^2 + lambda f_bj^2]`` (lambda =
    ``effort_weight``, f the scaled command) of the closed loop run for
    ``reference.shape[1]`` steps from ``states`` (network units; the
    controller's output is the emulator's f(k), both scaled by the same
    voltage scale). Step k maps the state s = (y(k-1), y(k-2), f(k-1), f(k-2))
    to f(k) = C(y(k-1), y(k-2)), y(k) = E(f(k), f(k-1), f(k-2), y(k-1), y(k-2))
    and the next state (y(k), y(k-1), f(k), f(k-1)). Going backwards with
    the adjoint a = (a_y1, a_y2, a_f1, a_f2) of the next state::

        g_y  = 2 w (y(k) - r(k)) / (B n) + a_y1          (on y(k))
        g_f  = dE/df(k) g_y + 2 lambda f(k) / (B n) + a_f1   (on f(k))
        dJ/dtheta_c += backprop of g_f through C
        a <- (dE/dy(k-1) g_y + dC/dy(k-1) g_f + a_y2,    dE/dy(k-2) g_y + dC/dy(k-2) g_f,
              dE/df(k-1) g_y + a_f2,                     dE/df(k-2) g_y)
    """
    batch, n_steps = reference.shape
    ys, fs, tape = _rollout(theta_c, theta_e, states, n_steps)
    residual = ys - reference
    scale = 1.0 / (batch * n_steps)
    cost = float((np.sum(states.weight[:, None] * residual * residual) + effort_weight * np.sum(fs * fs)) * scale)
    grad = np.zeros(CONTROLLER_NETWORK.n_parameters)
    a_y1 = a_y2 = a_f1 = a_f2 = np.zeros(batch)
    for j in range(n_steps - 1, -1, -1):
        xc, yc, hc, xe, ye, he = tape[j]
        g_y = 2.0 * scale * states.weight * residual[:, j] + a_y1
        _, g_xe = EMULATOR_NETWORK.backward(theta_e, xe, ye, he, g_y[:, None])
        # f(k) is the emulator's f(k) input, the effort term's and the next state's f(k-1)
        g_f = g_xe[:, 0] + 2.0 * scale * effort_weight * fs[:, j] + a_f1
        g_theta, g_xc = CONTROLLER_NETWORK.backward(theta_c, xc, yc, hc, g_f[:, None])
        grad += g_theta
        a_y1, a_y2, a_f1, a_f2 = (g_xe[:, 3] + g_xc[:, 0] + a_y2, g_xe[:, 4] + g_xc[:, 1], g_xe[:, 1] + a_f2,
                                  g_xe[:, 2])
    return cost, grad


@dataclasses.dataclass(frozen=True)
class ControllerFit:
    """A trained neurocontroller and how it got there."""

    controller: Neurocontroller
    reference: ReferenceModel
    initial_cost: float
    final_cost: float
    iterations: int
    settings: NeurocontrollerTrainingSettings


def train_controller(emulator: Emulator, records: Iterable[TailRecord], reference: ReferenceModel,
                     settings: NeurocontrollerTrainingSettings) -> ControllerFit:
    """Train a neurocontroller through the frozen ``emulator`` to follow ``reference`` (module docstring)."""
    records = list(records)
    _check_records(records)
    if reference.sample_rate_hz != records[0].sample_rate_hz:
        raise ConfigError(f"reference model at {reference.sample_rate_hz:g} Hz for records at "
                          f"{records[0].sample_rate_hz:g} Hz")
    rng = np.random.default_rng(settings.seed)
    scaling = emulator.scaling
    rate = records[0].sample_rate_hz
    if settings.initial_state_source == "free_oscillation":
        states = free_oscillation_states(scaling, reference.natural_frequency_hz, rate, settings, rng)
    else:
        period = int(round(rate / max(reference.natural_frequency_hz, 1.0)))
        states = initial_states(records, scaling, settings, period, rng)
    n_steps = int(round(settings.horizon_s * rate))
    target = reference.response(states.y[:, 0], states.y[:, 1], n_steps)
    theta_e = emulator.theta

    def fun(theta):
        return closed_loop_cost(theta, theta_e, states, target, settings.effort_weight)

    if settings.linear_start:
        theta0 = _linear_start(lambda th: fun(th)[0], emulator, reference, rng)
    else:
        theta0 = CONTROLLER_NETWORK.initial_parameters(rng)
    bounds = None
    if settings.odd:
        biases = _biases(CONTROLLER_NETWORK)
        theta0[biases] = 0.0
        bounds = [(0.0, 0.0) if b else (None, None) for b in biases]

    initial_cost = fun(theta0)[0]
    result = optimize.minimize(fun, theta0, jac=True, method="L-BFGS-B", bounds=bounds,
                               options={"maxiter": settings.iterations, "gtol": 1e-12, "ftol": 1e-15})
    return ControllerFit(Neurocontroller(result.x, scaling), reference, initial_cost, float(result.fun),
                         int(result.nit), settings)
