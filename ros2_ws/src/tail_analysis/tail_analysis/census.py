"""Direct simulation of the full ODE: the attractor census at one operating point, and up/down sweeps.

**Census** (:func:`census`): a large set of initial conditions integrated at one (F, Omega)
with the batch engine, in chunks; after each chunk every trajectory's response is fitted
(``response.harmonic_fit``) at the response frequency over the last two windows, and a
trajectory whose tail amplitudes changed by less than ``tolerance`` between them (or that
is at rest) is *settled* and leaves the batch; the rest go on until ``max_duration_s``
(then *unsettled*: still drifting, or modulated). Settled responses are grouped into
attractors by their amplitudes and the tails' phase relation, and labelled:

* ``trivial``: every tail below ``trivial_ue``;
* ``right-dominant`` / ``left-dominant``: the other tail's amplitude below
  ``dominance_ratio`` times the larger one (the phase relation is reported too);
* ``in phase`` / ``out of phase``: both tails large, phase difference within / beyond 90 degrees;
* ``escaped``: left the potential well (the model's validity), ``unsettled``.

These are the dissertation's five responses (ch. 2.5: trivial, right-dominant,
left-dominant, in phase, out of phase) plus the two outcomes a simulation must report.
Symmetric copies of one response (u -> -u: the same motion half an excitation period
later) are one attractor. Each attractor carries its basin fraction (share of the initial
conditions) and its modulation-frame state (p, q per oscillator: u ~ p cos(omega t) + q sin(omega t)
with the excitation's phase 0 at t = 0), which seeds the continuation.

**Sweeps** (:func:`sweep`): the experiments' stepped sine, by direct simulation: at each step
the excitation is retuned (phase-continuous), the state continues from the previous step,
the response settles for ``settle_s`` and is fitted over ``measure_s``. A tail at rest is
plucked by ``pluck_ue`` at the start of a step (as the experiments did, so that an unstable
trivial response can leave), and a trajectory that escapes restarts from rest at the next step.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from tail_common.config import param, validate
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters
from tail_common.signal_fits import harmonic_fit, phase_difference_rad, phase_relation
from tail_model.integrator import integrate, minimum_rate_hz
from tail_model.model import ModelCoefficients, escape_limits_ue

from .closed_loop import ABSORBER_SEED_UE, CaseBatch
from .modulation import CaseConfig

__all__ = ["SimulationSettings", "Attractor", "CensusResult", "SweepResult", "SettledStates", "settle", "census",
           "sweep", "steady_response",
           "initial_grid",
           "initial_random", "parameter_of", "DISSERTATION_TYPES"]

#: The dissertation's five coexisting responses (ch. 2.5, (a)-(e)).
DISSERTATION_TYPES = ("trivial", "right-dominant", "left-dominant", "in phase", "out of phase")


@dataclasses.dataclass(frozen=True)
class SimulationSettings:
    """Integration and steady-state detection of the census and the sweeps."""

    step_s: float = param(0.002, description="RK4 step; refused if below the fidelity limit at the case's forcing",
                          unit="s", gt=0.0)
    window_s: float = param(2.0, description="harmonic-fit window", unit="s", gt=0.0)
    chunk_s: float = param(10.0, description="census: integration between settling checks", unit="s", gt=0.0)
    max_duration_s: float = param(120.0, description="census: give up settling after this", unit="s", gt=0.0)
    tolerance: float = param(0.01, description="relative amplitude change between windows that counts as settled",
                             gt=0.0)
    trivial_ue: float = param(1.0, description="a tail below this amplitude is at rest", unit="ue", gt=0.0)
    dominance_ratio: float = param(1.0 / 3.0,
                                   description="smaller/larger tail amplitude below this: one tail dominates",
                                   gt=0.0, lt=1.0)
    cluster_ue: float = param(2.0, description="attractors closer than this (or cluster_relative) are one", unit="ue",
                              gt=0.0)
    cluster_relative: float = param(0.03, description="relative amplitude difference within one attractor", gt=0.0)
    settle_s: float = param(30.0, description="sweep: dwell before measuring at each step", unit="s", gt=0.0)
    measure_s: float = param(4.0, description="sweep: measuring window at each step", unit="s", gt=0.0)
    pluck_ue: float = param(1.0, description="sweep: pluck of a tail found at rest at the start of a step", unit="ue")
    pluck_tail: str = param("right", description="sweep: the tail plucked", choices=TAILS)
    escape_margin: float = param(1.25, description="escape at this multiple of a tail's well edge", gt=1.0)
    samples_per_period: int = param(12, description="recorded samples per response period for the fits", ge=4)
    batch_size: int = param(1200, description="census: trajectories integrated together", ge=1)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class Attractor:
    """One steady response found by the census."""

    kind: str                       # label (module docstring)
    amplitudes_ue: np.ndarray       # (m,) per oscillator (tails, then absorbers)
    phase_difference_rad: float     # left minus right, wrapped
    phase_relation: str             # 'in phase' / 'out of phase' ('' when trivial)
    basin_fraction: float
    count: int
    x: np.ndarray                   # modulation-frame (p, q) per oscillator of one member
    dissertation_type: str          # one of DISSERTATION_TYPES, or '' (escaped, unsettled)


@dataclasses.dataclass
class CensusResult:
    """Outcome of :func:`census`: attractors and, per initial condition, the attractor index."""

    case: CaseConfig
    initial_states: np.ndarray      # (n, 4) (u1, v1, u2, v2)
    attractor_of: np.ndarray        # (n,) index into attractors
    attractors: list
    duration_s: np.ndarray          # (n,) simulated time until settled (or the cap)

    def nontrivial(self) -> list:
        """Settled attractors other than the trivial one."""
        return [a for a in self.attractors if a.dissertation_type and a.kind != "trivial"]


@dataclasses.dataclass
class SweepResult:
    """Outcome of :func:`sweep`: one row per step of each sweep."""

    parameter_name: str
    parameter: np.ndarray           # (k,)
    direction: np.ndarray           # (k,) 'up' / 'down'
    sweep_id: np.ndarray            # (k,) which sweep (case) of the batch
    amplitudes_ue: np.ndarray       # (k, m)
    phase_difference_rad: np.ndarray
    settled: np.ndarray             # (k,) bool
    escaped: np.ndarray             # (k,) bool

    def curve(self, sweep_id: int, direction: str) -> tuple[np.ndarray, np.ndarray]:
        """(parameter, amplitudes) of one sweep in its own order."""
        rows = (self.sweep_id == sweep_id) & (self.direction == direction)
        return self.parameter[rows], self.amplitudes_ue[rows]


def parameter_of(case: CaseConfig, name: str) -> float:
    """Value of a continuation parameter in a case (for plotting census points)."""
    return case.parameter(name)


def initial_grid(right_ue: tuple[float, float], left_ue: tuple[float, float], n_right: int, n_left: int) -> np.ndarray:
    """Initial conditions on the (u1, u2) slice at rest: shape (n_right * n_left, 4), left index fastest."""
    if n_right < 1 or n_left < 1:
        raise ConfigError("a basin grid needs at least one point per axis")
    u1, u2 = np.meshgrid(np.linspace(*right_ue, n_right), np.linspace(*left_ue, n_left), indexing="ij")
    z = np.zeros(u1.size)
    return np.column_stack([u1.ravel(), z, u2.ravel(), z])


def initial_random(plant: PlantParameters, count: int, seed: int = 0, fraction_of_edge: float = 0.9) -> np.ndarray:
    """Random initial conditions: each tail's (u, u'/W) uniform in a disc of ``fraction_of_edge`` x its well edge."""
    rng = np.random.default_rng(seed)
    out = np.empty((count, 4))
    for i, name in enumerate(TAILS):
        edge = plant.well_edge_ue(name) * fraction_of_edge
        w = math.sqrt(plant.tail(name).natural_frequency_rad_s ** 2 + plant.coupling_per_s2)
        r = edge * np.sqrt(rng.uniform(size=count))
        phi = rng.uniform(0, 2 * math.pi, size=count)
        out[:, 2 * i], out[:, 2 * i + 1] = r * np.cos(phi), -w * r * np.sin(phi)
    return out


def _check_step(plant: PlantParameters, settings: SimulationSettings, cases: Sequence[CaseConfig]) -> None:
    top = max(c.amplitude_g if c.excitation == "parametric" else 0.0 for c in cases)
    rate = minimum_rate_hz(plant, max(top, 1e-3))
    if 1.0 / settings.step_s < rate:
        raise ConfigError(f"step_s = {settings.step_s:g} s is too coarse for RK4 on this model at {top:g} g; "
                          f"accepted: step_s <= {1.0 / rate:.4g} s")


def _coefficients(plant: PlantParameters, cases: Sequence[CaseConfig]):
    clamped = {c.clamped_tail for c in cases}
    if clamped == {"none"}:
        return ModelCoefficients.from_parameters(plant)
    return ModelCoefficients.stack([ModelCoefficients.from_parameters(
        plant, () if c.clamped_tail == "none" else (c.clamped_tail,)) for c in cases])


def _fit(t_s: np.ndarray, rows: np.ndarray, omega_rad_s: float):
    """Amplitude and (p, q) of one recorded signal at omega: u ~ p cos(omega t) + q sin(omega t)."""
    fit = harmonic_fit(t_s, rows, omega_rad_s / (2.0 * math.pi))
    return fit, fit.amplitude * math.cos(fit.phase_rad), -fit.amplitude * math.sin(fit.phase_rad)


class _Runner:
    """Integrates a :class:`CaseBatch` in pieces and fits the responses of the last window(s)."""

    def __init__(self, plant: PlantParameters, batch: CaseBatch, settings: SimulationSettings, state: np.ndarray):
        self.plant, self.batch, self.settings = plant, batch, settings
        self.limits = escape_limits_ue(plant, settings.escape_margin)
        self.coefficients = _coefficients(plant, batch.cases)
        self.state = state  # (rows, n)
        self.t = 0.0
        self.escaped = np.zeros(batch.n, dtype=bool)

    def run(self, duration_s: float, record_s: float):
        """Advance; returns (t, recorded (m, rows, n)) over the last ``record_s`` seconds."""
        st = self.settings
        h = st.step_s
        omega = max(self.batch.response_frequencies_rad_s()[0].max(), self.batch.response_frequencies_rad_s()[1].max())
        every = max(1, int(2 * math.pi / omega / st.samples_per_period / h))
        n_record = int(round(record_s / h / every)) * every
        n_total = int(round(duration_s / h))
        n_quiet = n_total - n_record
        kw = dict(escape_limits_ue=self.limits, feedback=self.batch.feedback)
        if n_quiet > 0:
            tr = integrate(self.coefficients, tuple(self._rows()), self.t, n_quiet * h, h, self.batch.forcing,
                           record_every=n_quiet, **kw)
            self._absorb(tr, n_quiet * h)
        tr = integrate(self.coefficients, tuple(self._rows()), self.t, n_record * h, h, self.batch.forcing,
                       record_every=every, **kw)
        self._absorb(tr, n_record * h)
        return tr.t_s, tr.state

    def _rows(self):
        return list(self.state[: 4 + (self.batch.feedback.n_states if self.batch.feedback is not None else 0)])

    def _absorb(self, tr, duration: float) -> None:
        final = np.asarray(tr.final_state)
        self.state[: final.shape[0]] = final
        self.escaped |= np.asarray(tr.escaped)
        self.t += duration

    def fits(self, t_s: np.ndarray, rec: np.ndarray, members: np.ndarray, window_s: float):
        """Per member: (amplitudes (windows, m), x (m*2,) of the last window, phase difference) over 2 windows."""
        om_t, om_f = self.batch.response_frequencies_rad_s()
        m = self.batch.n_oscillators()
        rows = [0, 2, 4, 5][:m]
        amps = np.zeros((len(members), 2, m))
        xs = np.zeros((len(members), 2 * m))
        dphi = np.zeros(len(members))
        end = t_s[-1]
        windows = [(t_s > end - 2 * window_s) & (t_s <= end - window_s), t_s > end - window_s]
        for k, j in enumerate(members):
            for w_i, mask in enumerate(windows):
                fits = []
                for o, r in enumerate(rows):
                    omega = om_t[j] if o < 2 else om_f[j]
                    fit, p, q = _fit(t_s[mask], rec[mask, r, j], omega)
                    amps[k, w_i, o] = fit.amplitude
                    fits.append(fit)
                    if w_i == 1:
                        xs[k, 2 * o], xs[k, 2 * o + 1] = p, q
                if w_i == 1:
                    dphi[k] = phase_difference_rad(fits[0], fits[1])
        return amps, xs, dphi


def _settled(amps: np.ndarray, settings: SimulationSettings, small_ue: float = 0.0) -> np.ndarray:
    """(members,) True where the tails' amplitudes agree between the two windows (or are at rest).

    A response whose tails are all below ``small_ue`` only counts once at rest: near the
    parametric threshold the trivial response decays so slowly that two windows cannot tell
    it from a steady one (the census uses 10 x trivial_ue).
    """
    tails = amps[:, :, :2]
    last, prev = tails[:, 1], tails[:, 0]
    rest = (tails < settings.trivial_ue).all(axis=(1, 2))
    steady = (np.abs(last - prev) <= settings.tolerance * np.maximum(last, settings.trivial_ue)).all(axis=1)
    return rest | (steady & (last.max(axis=1) >= small_ue))


def _label(amps: np.ndarray, dphi: float, settings: SimulationSettings) -> tuple[str, str, str]:
    """(kind, phase relation, dissertation type) of a settled response with tail amplitudes amps[:2]."""
    a1, a2 = amps[0], amps[1]
    if max(a1, a2) < settings.trivial_ue:
        return "trivial", "", "trivial"
    relation = phase_relation(dphi)
    if min(a1, a2) < settings.dominance_ratio * max(a1, a2):
        kind = "right-dominant" if a1 > a2 else "left-dominant"
        return f"{kind}, {relation}", relation, kind
    return relation, relation, relation


@dataclasses.dataclass
class SettledStates:
    """Per initial condition, what :func:`settle` found (before grouping into attractors).

    ``amplitudes_ue`` (n, 4) per oscillator (tails, then absorbers; zeros where absent) of the last
    window, ``x`` (n, 8) its modulation-frame (p, q), ``phase_difference_rad`` (n,) left minus right,
    ``status`` (n,) 'settled' / 'escaped' / 'unsettled', ``duration_s`` (n,) simulated time.
    """

    amplitudes_ue: np.ndarray
    x: np.ndarray
    phase_difference_rad: np.ndarray
    status: np.ndarray
    duration_s: np.ndarray

    def labels(self, settings: SimulationSettings) -> tuple[np.ndarray, np.ndarray]:
        """(kind, dissertation type) of every initial condition: the census's classification, point by point."""
        kinds = np.empty(len(self.status), dtype=object)
        types = np.empty(len(self.status), dtype=object)
        for j, status in enumerate(self.status):
            if status in ("escaped", "unsettled"):
                kinds[j], types[j] = status, ""
            else:
                kinds[j], _, types[j] = _label(self.amplitudes_ue[j], self.phase_difference_rad[j], settings)
        return kinds, types


def settle(plant: PlantParameters, cases: Sequence[CaseConfig], initial_states: np.ndarray,
           settings: SimulationSettings = SimulationSettings()) -> SettledStates:
    """Integrate every initial condition (one case each) until its response settles (module docstring).

    Each trajectory's outcome depends only on its own case and initial state and on the batch's highest
    response frequency (which sets the fits' recording interval), never otherwise on the others in its
    batch (the batch engine is elementwise): the census of a set of points at one frequency is the
    union of the censuses of its parts.
    """
    initial_states = np.asarray(initial_states, dtype=float)
    cases = list(cases)
    if initial_states.ndim != 2 or initial_states.shape[1] != 4 or len(initial_states) == 0:
        raise ConfigError("census needs initial states of shape (n, 4) with n >= 1")
    if len(cases) != len(initial_states):
        raise ConfigError(f"settle needs one case per initial state, got {len(cases)} for {len(initial_states)}")
    _check_step(plant, settings, cases)
    n = len(initial_states)
    final_amps = np.zeros((n, 4))
    final_x = np.zeros((n, 8))
    final_dphi = np.zeros(n)
    status = np.full(n, "", dtype=object)  # settled / escaped / unsettled
    duration = np.zeros(n)
    for lo in range(0, n, settings.batch_size):
        idx = np.arange(lo, min(n, lo + settings.batch_size))
        batch = CaseBatch(plant, [cases[i] for i in idx])
        state = np.vstack([initial_states[idx].T, batch.initial_controller_states()])
        runner = _Runner(plant, batch, settings, state)
        active = np.arange(len(idx))
        while active.size:
            runner.batch = CaseBatch(plant, [cases[i] for i in idx[active]])  # same excitation, phase 0 at t = 0
            t_s, rec = runner.run(settings.chunk_s, 2 * settings.window_s)
            amps, xs, dphi = runner.fits(t_s, rec, np.arange(len(active)), settings.window_s)
            m = amps.shape[2]
            done = _settled(amps, settings, small_ue=10.0 * settings.trivial_ue) | runner.escaped
            out_of_time = runner.t >= settings.max_duration_s - 1e-9
            finished = done | out_of_time
            g = idx[active[finished]]
            final_amps[g, :m] = amps[finished, 1]
            final_x[g, : 2 * m] = xs[finished]
            final_dphi[g] = dphi[finished]
            duration[g] = runner.t
            status[g] = np.where(runner.escaped[finished], "escaped",
                                 np.where(done[finished], "settled", "unsettled"))
            keep = ~finished
            active = active[keep]
            runner.state = runner.state[:, keep]
            runner.escaped = runner.escaped[keep]
    return SettledStates(final_amps, final_x, final_dphi, status, duration)


def census(plant: PlantParameters, case: CaseConfig, initial_states: np.ndarray,
           settings: SimulationSettings = SimulationSettings()) -> CensusResult:
    """Integrate every initial condition at the case's (F, Omega) and classify the steady responses.

    Parameters
    ----------
    initial_states : (n, 4) tails' (u1, v1, u2, v2); absorbers start at rest (seeded)

    Returns
    -------
    CensusResult
    """
    initial_states = np.asarray(initial_states, dtype=float)
    if initial_states.ndim != 2 or initial_states.shape[1] != 4 or len(initial_states) == 0:
        raise ConfigError("census needs initial states of shape (n, 4) with n >= 1")
    s = settle(plant, [case] * len(initial_states), initial_states, settings)
    return _group(case, initial_states, s.amplitudes_ue, s.x, s.phase_difference_rad, s.status, s.duration_s,
                  settings, plant)


def _group(case, initial_states, amps, xs, dphi, status, duration, settings, plant) -> CensusResult:
    n = len(initial_states)
    m = 4 if case.has_absorbers else 2
    attractors: list[Attractor] = []
    keys: list[tuple] = []
    attractor_of = np.full(n, -1)
    for j in range(n):
        if status[j] in ("escaped", "unsettled"):
            key = (status[j],)
        else:
            kind, relation, diss = _label(amps[j], dphi[j], settings)
            key = (kind, amps[j, :m])
        found = -1
        for a_i, k in enumerate(keys):
            if k[0] != key[0]:
                continue
            if len(key) == 1 or k[0] == "trivial":
                found = a_i
                break
            diff = np.abs(k[1] - key[1])
            if (diff <= max(settings.cluster_ue, settings.cluster_relative * max(k[1].max(), key[1].max()))).all():
                found = a_i
                break
        if found < 0:
            keys.append(key)
            found = len(keys) - 1
        attractor_of[j] = found
    for a_i, key in enumerate(keys):
        members = np.flatnonzero(attractor_of == a_i)
        first = members[0]
        if key[0] in ("escaped", "unsettled"):
            att = Attractor(key[0], np.full(m, np.nan), float("nan"), "", len(members) / n, len(members),
                            np.full(2 * m, np.nan), "")
        else:
            kind, relation, diss = _label(amps[first], dphi[first], settings)
            mean_amps = amps[members, :m].mean(axis=0)
            att = Attractor(kind, mean_amps, float(dphi[first]), relation, len(members) / n, len(members),
                            xs[first, : 2 * m], diss)
        attractors.append(att)
    order = sorted(range(len(attractors)), key=lambda i: -attractors[i].basin_fraction)
    remap = np.empty(len(order), dtype=int)
    remap[order] = np.arange(len(order))
    return CensusResult(case=case, initial_states=initial_states, attractor_of=remap[attractor_of],
                        attractors=[attractors[i] for i in order], duration_s=duration)


def sweep(plant: PlantParameters, cases: Sequence[CaseConfig], parameter: str, values: Sequence[float],
          settings: SimulationSettings = SimulationSettings(), directions: Sequence[str] = ("up", "down"),
          seed_states: np.ndarray | None = None) -> SweepResult:
    """Stepped sweeps of ``parameter`` over ``values`` by direct simulation, every case and direction at once.

    Parameters
    ----------
    cases : the cases swept (their value of ``parameter`` is replaced step by step)
    parameter : ``frequency_hz``, ``amplitude_g`` or ``gain``
    values : the steps of an up sweep, increasing (one list for every case, or one row per case);
        a down sweep runs them in reverse
    directions : any of 'up', 'down'
    seed_states : optional (len(cases) * len(directions), 4) tails' state at the first step;
        default at rest (then plucked)
    """
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = np.broadcast_to(values, (len(cases), values.size))
    if values.ndim != 2 or values.shape[0] != len(cases) or values.shape[1] < 1 or not np.isfinite(values).all():
        raise ConfigError("a sweep needs a non-empty list of finite parameter values (one list, or one per case)")
    if values.shape[1] > 1 and not (np.diff(values, axis=1) > 0).all():
        raise ConfigError("sweep values must increase (a down sweep runs them in reverse)")
    for d in directions:
        if d not in ("up", "down"):
            raise ConfigError(f"sweep direction {d!r} is unknown; accepted: up, down")
    runs = [(i, d) for i, _ in enumerate(cases) for d in directions]
    n_steps = values.shape[1]

    def value(i: int, d: str, k: int) -> float:
        return float(values[i, k] if d == "up" else values[i, n_steps - 1 - k])

    def step_cases(k: int) -> list:
        return [cases[i].with_parameter(parameter, value(i, d, k)) for i, d in runs]

    all_cases = [c for k in range(n_steps) for c in step_cases(k)]
    _check_step(plant, settings, all_cases)
    batch = CaseBatch(plant, step_cases(0))
    tails = np.zeros((4, len(runs))) if seed_states is None else np.asarray(seed_states, dtype=float).T
    state = np.vstack([tails, batch.initial_controller_states()])
    runner = _Runner(plant, batch, settings, state)
    pluck_row = 0 if settings.pluck_tail == "right" else 2
    linear_w = np.array([[math.sqrt(plant.tail(t).natural_frequency_rad_s ** 2 + plant.coupling_per_s2)]
                         for t in TAILS])
    rows = []
    for k in range(n_steps):
        if k:
            batch.retune(step_cases(k), runner.t)
        # Amplitude estimate sqrt(u^2 + (u'/W)^2) of each tail.
        amplitude = np.hypot(runner.state[[0, 2]], runner.state[[1, 3]] / linear_w)
        at_rest = (amplitude < settings.trivial_ue).all(axis=0)
        restart = runner.escaped
        runner.state[:4, restart] = 0.0
        runner.state[4:, restart] = batch.initial_controller_states()[:, restart]
        runner.state[pluck_row, at_rest | restart] += settings.pluck_ue
        if batch.has_absorbers:
            sat = np.array([c.control == "saturation" for c in batch.cases])
            quiet = sat & (np.abs(runner.state[4:6]) < ABSORBER_SEED_UE).all(axis=0)
            runner.state[4:6, quiet] = ABSORBER_SEED_UE
        runner.escaped = np.zeros(len(runs), dtype=bool)
        t_s, rec = runner.run(settings.settle_s + settings.measure_s, settings.measure_s)
        amps, _, dphi = runner.fits(t_s, rec, np.arange(len(runs)), 0.5 * settings.measure_s)
        settled = _settled(amps, settings)
        for j, (i, d) in enumerate(runs):
            rows.append((value(i, d, k), d, i, amps[j, 1], dphi[j], settled[j], runner.escaped[j]))
    m = rows[0][3].shape[0]
    return SweepResult(parameter_name=parameter, parameter=np.array([r[0] for r in rows]),
                       direction=np.array([r[1] for r in rows]), sweep_id=np.array([r[2] for r in rows]),
                       amplitudes_ue=np.array([r[3] for r in rows]).reshape(-1, m),
                       phase_difference_rad=np.array([r[4] for r in rows]), settled=np.array([r[5] for r in rows]),
                       escaped=np.array([r[6] for r in rows]))


def steady_response(plant: PlantParameters, cases: Sequence[CaseConfig], states: np.ndarray, duration_s: float,
                    settings: SimulationSettings = SimulationSettings()):
    """Long-time direct simulation of each case from its own initial state, all in one batch.

    Parameters
    ----------
    cases : one case per trajectory (mixed cases and laws allowed)
    states : (n, 8) initial (u1, v1, u2, v2, u_f right, u_f left, u_f' right, u_f' left), e.g. from
        :func:`~tail_analysis.closed_loop.state_from_modulation`
    duration_s : simulated time; the response is fitted over the last ``settings.window_s``

    Returns
    -------
    (amplitudes (n, m) of the last window, settled (n,) against the window before, escaped (n,))
    """
    states = np.asarray(states, dtype=float)
    if states.shape != (len(cases), 8):
        raise ConfigError(f"steady_response needs one 8-component state per case, got shape {states.shape}")
    _check_step(plant, settings, cases)
    batch = CaseBatch(plant, cases)
    state = states.T.copy() if batch.has_absorbers else states.T[:4].copy()
    runner = _Runner(plant, batch, settings, state)
    t_s, rec = runner.run(duration_s, 2 * settings.window_s)
    amps, _, _ = runner.fits(t_s, rec, np.arange(len(cases)), settings.window_s)
    return amps[:, 1], _settled(amps, settings), runner.escaped.copy()
