"""Control-based continuation's outer loop, ROS-free: from measured windows to the next excitation and references.

Control-based continuation (Sieber & Krauskopf 2008; Barton & Sieber 2013; Renson,
Barton & Neild 2016-2019) measures the periodic responses of a forced structure,
unstable ones included: every controlled tail runs the ``cbc`` law
(:mod:`tail_controllers.laws.cbc`), PD feedback that makes the orbit near a periodic
reference stable, and this driver moves the references and the excitation until the
feedback has nothing left to do -- its fundamental and harmonics vanish. A feedback
that does nothing does not change the orbit, so the orbit is one of the uncontrolled
rig, stable or not.

The driver
----------
:class:`ContinuationDriver` consumes the rig's samples in order (``take``) and emits
the excitation segments the rig runs next (the segment stream of
``tail_common.segments``; a plant waits for a segment it does not have, so in
lockstep the loop is deterministic: the next segment depends only on the samples).
Each **trial** is a settle segment carrying the controllers' new parameters as
program ``controller`` events, then measurement windows of ``measure_s``, repeated
while the response is still changing (up to ``max_settle_s``). Every window's
strain and control force (``K V``, the commanded voltage times the actuator gain)
are fitted with :func:`tail_common.signal_fits.fourier_fit` at the response
frequency and ``harmonics`` harmonics.

The continuation (choices where the issue leaves a choice)
-----------------------------------------------------------
* **Parameter: the amplitude A of the first controlled tail's reference fundamental**
  (``start_ue`` .. ``stop_ue`` in steps of ``step_ue``). The excitation frequency is
  fixed, the excitation amplitude F is an unknown: the force-response curve F(A) is
  single-valued in A, so the grid goes through both folds of an S-curve and its
  unstable middle branch without arclength steps.
* **Unknowns** (``u``): F; the reference phase psi of the first tail (its reference
  fundamental is ``A exp(i psi)`` relative to the excitation); that tail's reference
  harmonics 2 .. N; every other controlled tail's reference harmonics 1 .. N (complex).
  **Equations**: every controlled tail's control force has no component at harmonics
  1 .. N. As many equations as unknowns.
* **Solver: quasi-Newton.** At the first point the Jacobian's columns of F, psi and
  the other tails' fundamentals are measured by finite differences (one trial each,
  ``jacobian_step``); the harmonic columns start from the feedback's own gain
  ``Kp + i k w Kd`` (the plant is stiff above resonance, so the reference harmonic
  passes to the control almost unchanged). Every later trial corrects the Jacobian by
  Broyden's rank-one update, skipped when the change in the residual is within 20
  standard errors of the fits (noise would only corrupt it). The Jacobian is carried
  from point to point; the predictor extrapolates the last two points' unknowns
  linearly in A. A Newton step is shortened to at most ``max_step`` of F, 0.3 rad of
  psi and ``max_step`` of A in any reference coefficient.
* **Time**: the excitation is ``F cos(2 pi f t)`` in rig time t and each reference is
  written in rig time too (``cbc`` law), so they are phase-locked without a sync line;
  the response frequency is f (primary) or f / 2 (parametric).

Acceptance of a point
---------------------
* **Settled**: every tail's fundamental (complex: amplitude and phase) agrees between
  the two halves of the window within ``steady_tolerance`` of its amplitude (or 4
  standard errors, whichever is larger). Every tail, not only the first: an
  uncontrolled tail is the rig's least damped part. With the right tail controlled
  alone, the closed loop keeps a mode that is mostly the left tail, at 9.17 Hz,
  decaying at only 0.07 1/s (its own damping plus what the coupling lends it; the
  quadratic damping adds 0.03 .. 0.1 1/s at 6 .. 20 ue): every reference update
  starts a transient there which the coupling (87 1/s^2) feeds into the right
  tail's control force, and which a 1 s window fitted at 8.8 Hz cannot tell from
  the fundamental (0.37 Hz away). Checking the held tail alone called such windows
  steady, and the Newton iteration chased the transient (README, Control-based
  continuation: "the right tail controlled alone").
* **Within the actuator's authority**: no controlled tail's command reaches
  ``authority_fraction`` of its voltage limit in any window of the point. A point the
  feedback cannot hold this way is reported as ``beyond_authority`` and never
  accepted; a response that does not settle within ``max_settle_s`` as ``unsettled``.
* **Non-invasive**: every controlled tail's control fundamental and harmonics below
  ``tolerance`` of the excitation force: ``F K_e max(g)`` (primary), the parametric
  forcing's fundamental ``eta F A / 2`` of the first tail (parametric).
* **Gain doubling** (``gain_check``): the feedback gains doubled, the first tail's
  amplitude must not change by more than ``gain_check_tolerance`` of A or four
  standard errors of the difference, whichever is larger: a point held by the
  feedback would move.

Every point -- accepted or not, with its status and reason, its iterations, its
invasiveness, its settle time and the rig-time windows of its data -- is a
:class:`CBCPoint`; the node publishes each as a JSON document (``/cbc/points``), so
the bag holds the points beside their raw samples.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterator, Sequence

import numpy as np

from tail_common.config import param, validate
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters, tail_index
from tail_common.segments import OPEN_END, Event, Segment, StepInfo
from tail_common.signal_fits import FourierFit, fourier_fit

from .settings import CBC_HARMONICS

__all__ = ["CBC_EXCITATIONS", "FAILURE_POLICIES", "POINT_STATUSES", "CBCDriverSettings", "WindowMeasurement",
           "CBCIteration", "CBCPoint", "ContinuationDriver", "PRIMARY_S_CURVE", "default_driver_settings",
           "rig_facts"]

#: ``primary``: exciter PZTs, response at the excitation frequency; ``parametric``: shaker, response at half of it.
CBC_EXCITATIONS = ("primary", "parametric")
#: What the driver does after a point that is not accepted.
FAILURE_POLICIES = ("stop", "skip")
#: A point's outcome.
POINT_STATUSES = ("accepted", "not_converged", "unsettled", "beyond_authority", "invasive")


@dataclasses.dataclass(frozen=True, kw_only=True)
class CBCDriverSettings:
    """A control-based continuation run: the case, the grid, the feedback, the tests (module docstring)."""

    excitation: str = param("primary", description="primary (exciter PZTs) or parametric (shaker)",
                            choices=CBC_EXCITATIONS)
    frequency_hz: float = param(description="excitation frequency (fixed along the branch)", unit="Hz", gt=0.0)
    exciter_gain: tuple[float, ...] = param((1.0, 0.0), description="primary: (right, left) exciter drive per g")
    tails: tuple[str, ...] = param(("right", "left"), description="controlled tails; the first carries the "
                                   "continuation parameter")
    start_ue: float = param(description="first reference amplitude A of the first tail", unit="ue", gt=0.0)
    stop_ue: float = param(description="last reference amplitude (included when on the grid)", unit="ue", gt=0.0)
    step_ue: float = param(description="amplitude increment (its sign follows start -> stop)", unit="ue", gt=0.0)
    initial_forcing_g: float = param(description="guess of F at the first point", unit="g", gt=0.0)
    initial_phase_rad: float = param(0.0, description="guess of the first tail's reference phase at the first point",
                                     unit="rad")
    harmonics: int = param(3, description="reference harmonics made non-invasive (1 .. 5)", ge=1, le=CBC_HARMONICS)
    proportional_gain_per_s2: float = param(300.0, description="Kp of every controlled tail's cbc law",
                                            unit="1/s^2", ge=0.0)
    derivative_gain_per_s: float = param(20.0, description="Kd of every controlled tail's cbc law", unit="1/s",
                                         gt=0.0)
    settle_s: float = param(0.5, description="wait after each reference update before measuring", unit="s", gt=0.0)
    measure_s: float = param(1.0, description="measurement window", unit="s", gt=0.0)
    max_settle_s: float = param(10.0, description="a response still changing this long after an update is unsettled",
                                unit="s", gt=0.0)
    steady_tolerance: float = param(2.0e-3, description="settled: relative change of every tail's fundamental "
                                    "within a window",
                                    gt=0.0)
    tolerance: float = param(2.0e-3, description="accepted control fundamental / excitation force "
                             "(non-invasiveness)", gt=0.0, lt=1.0)
    harmonic_tolerance: float = param(1.0e-2, description="accepted control harmonics 2 .. N / excitation force",
                                      gt=0.0, lt=1.0)
    max_iterations: int = param(10, description="Newton iterations per point", ge=1)
    jacobian_step: float = param(0.03, description="finite-difference step at the first point (of F, rad of psi, of A)",
                                 gt=0.0, le=0.5)
    jacobian_refresh_ratio: float = param(
        0.3, description="a Newton step that leaves more than this fraction of the fundamentals' residual re-measures "
        "the Jacobian's F and psi columns", gt=0.0, le=1.0)
    max_step: float = param(0.2, description="longest Newton step: this fraction of F and of A", gt=0.0, le=1.0)
    gain_check: bool = param(True, description="double the gains at every accepted point and check the amplitude")
    gain_check_tolerance: float = param(2.0e-3, description="accepted relative amplitude change when the gains double",
                                        gt=0.0)
    authority_fraction: float = param(0.9, description="a command reaching this fraction of the voltage limit is "
                                      "beyond the actuator's authority", gt=0.0, le=1.0)
    voltage_limit_v: tuple[float, ...] = param((200.0, 200.0), description="(right, left) controllers' safety "
                                               "voltage limit", unit="V")
    actuator_gain_ue_per_s2_v: tuple[float, ...] = param((100.0, 100.0), description="(right, left) K: force per "
                                                         "PZT volt", unit="ue/(s^2 V)")
    exciter_force_ue_per_s2_per_g: float = param(9000.0, description="primary: exciter force per g",
                                                 unit="(ue/s^2)/g", gt=0.0)
    parametric_gain_per_s2_g: tuple[float, ...] = param((161.549, 275.129), description="parametric: (right, left) "
                                                        "eta, for the invasiveness scale", unit="1/(s^2 g)")
    on_failure: str = param("stop", description="after a point that is not accepted: stop, or skip to the next",
                            choices=FAILURE_POLICIES)

    def __post_init__(self) -> None:
        validate(self)
        if not self.tails or len(set(self.tails)) != len(self.tails) or any(t not in TAILS for t in self.tails):
            raise ConfigError(f"tails = {list(self.tails)!r} must name distinct tails among {', '.join(TAILS)}")
        for name in ("exciter_gain", "voltage_limit_v", "actuator_gain_ue_per_s2_v", "parametric_gain_per_s2_g"):
            value = getattr(self, name)
            if len(value) != 2 or not all(math.isfinite(v) for v in value):
                raise ConfigError(f"{name} = {list(value)!r} must be two finite numbers (right, left)")
        if min(self.voltage_limit_v) <= 0 or min(self.actuator_gain_ue_per_s2_v) <= 0:
            raise ConfigError("voltage_limit_v and actuator_gain_ue_per_s2_v must be > 0")
        if self.excitation == "primary" and max(self.exciter_gain) <= 0.0:
            raise ConfigError(f"exciter_gain = {list(self.exciter_gain)!r} drives no tail; give a gain > 0")
        if self.excitation == "parametric" and self.parametric_gain_per_s2_g[tail_index(self.tails[0])] <= 0.0:
            raise ConfigError("parametric_gain_per_s2_g of the first tail must be > 0")
        if self.max_settle_s < self.settle_s + self.measure_s:
            raise ConfigError(f"max_settle_s = {self.max_settle_s:g} must be at least settle_s + measure_s = "
                              f"{self.settle_s + self.measure_s:g}")

    @property
    def response_ratio(self) -> int:
        """Excitation frequency over response frequency: 1 (primary) or 2 (parametric)."""
        return 1 if self.excitation == "primary" else 2

    @property
    def response_frequency_hz(self) -> float:
        """Frequency of the response's fundamental."""
        return self.frequency_hz / self.response_ratio

    def amplitudes_ue(self) -> list[float]:
        """The grid of reference amplitudes, in order."""
        direction = 1.0 if self.stop_ue >= self.start_ue else -1.0
        n = int(math.floor(abs(self.stop_ue - self.start_ue) / self.step_ue + 1e-9))
        return [round(self.start_ue + direction * j * self.step_ue, 9) for j in range(n + 1)]


#: The run a driver started without parameters makes: the right tail's force response at 8.8 Hz, exciter on the
#: right tail, both tails controlled -- an S-curve with folds near 63 and 99 ue (README, Control-based continuation).
PRIMARY_S_CURVE = dict(excitation="primary", frequency_hz=8.8, exciter_gain=(1.0, 0.0), tails=("right", "left"),
                       start_ue=20.0, stop_ue=125.0, step_ue=5.0, initial_forcing_g=0.6)


def rig_facts(plant: PlantParameters) -> dict[str, Any]:
    """The driver settings that describe the rig (actuator gains, exciter conversion, eta), from ``plant``."""
    return dict(
        actuator_gain_ue_per_s2_v=tuple(plant.tail(t).actuator_gain_ue_per_s2_v for t in TAILS),
        exciter_force_ue_per_s2_per_g=plant.exciter_force_ue_per_s2_per_g,
        parametric_gain_per_s2_g=tuple(plant.tail(t).parametric_gain_per_s2_g for t in TAILS),
    )


def default_driver_settings(plant: PlantParameters, **fields: Any) -> CBCDriverSettings:
    """Driver settings whose rig facts (actuator gains, exciter conversion, eta) come from ``plant``."""
    return CBCDriverSettings(**{**rig_facts(plant), **fields})


@dataclasses.dataclass(frozen=True)
class WindowMeasurement:
    """What one trial measured, from its last window.

    ``response`` / ``control``: per tail (right, left), the Fourier fit of the strain
    and of the control force K V over the window; ``peak_voltage_v`` the largest
    |command| of each tail over every window of the trial.
    """

    start_s: float
    end_s: float
    settle_time_s: float
    settled: bool
    response: tuple[FourierFit, FourierFit]
    control: tuple[FourierFit, FourierFit]
    peak_voltage_v: tuple[float, float]


@dataclasses.dataclass(frozen=True)
class CBCIteration:
    """One trial of a point: what was applied and what came back."""

    kind: str  # "probe" (finite difference), "newton", "gain_check"
    forcing_g: float
    phase_rad: float
    references_ue: dict  # tail -> complex reference coefficients (harmonics 1 .. N)
    measurement: WindowMeasurement
    invasiveness: dict  # tail -> |control harmonic k| / excitation force, k = 1 .. N

    def summary(self) -> dict:
        """JSON-ready summary."""
        m = self.measurement
        return {
            "kind": self.kind, "forcing_g": self.forcing_g, "phase_rad": self.phase_rad,
            "window_s": [m.start_s, m.end_s], "settle_time_s": m.settle_time_s, "settled": m.settled,
            "references_ue": {t: _complex_list(r) for t, r in self.references_ue.items()},
            "response_ue": {t: _complex_list(m.response[tail_index(t)].coefficients) for t in TAILS},
            "control_ue_per_s2": {t: _complex_list(m.control[tail_index(t)].coefficients) for t in TAILS},
            "peak_voltage_v": list(m.peak_voltage_v),
            "invasiveness": {t: [float(v) for v in inv] for t, inv in self.invasiveness.items()},
        }


def _complex_list(values) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


@dataclasses.dataclass(frozen=True)
class CBCPoint:
    """One point of the branch: its status, the orbit measured, how non-invasive it is, what it cost.

    ``amplitude_ue``: fundamental amplitude of (right, left) in the accepted (or last)
    window; ``forcing_g``: the excitation amplitude F; ``phase_rad``: the first tail's
    response phase relative to the excitation (parametric: relative to half its phase);
    ``invasiveness``: per controlled tail, the largest control harmonic over the excitation
    force (fundamental first in ``iterations``); ``settle_time_s``: rig time from the last
    reference update to the window measured; ``rig_time_s``: rig time the point took.
    """

    index: int
    reference_amplitude_ue: float
    status: str
    reason: str
    amplitude_ue: tuple[float, float]
    forcing_g: float
    phase_rad: float
    invasiveness: dict
    fundamental_invasiveness: dict
    gain_check_change: float | None
    iterations: tuple[CBCIteration, ...]
    settle_time_s: float
    rig_time_s: float
    window_s: tuple[float, float]
    newton_iterations: int

    @property
    def accepted(self) -> bool:
        """True when the point passed every test."""
        return self.status == "accepted"

    def to_document(self) -> dict:
        """The JSON body of the ``/cbc/points`` message."""
        return {
            "index": self.index, "reference_amplitude_ue": self.reference_amplitude_ue, "status": self.status,
            "reason": self.reason, "amplitude_ue": list(self.amplitude_ue), "forcing_g": self.forcing_g,
            "phase_rad": self.phase_rad, "invasiveness": self.invasiveness,
            "fundamental_invasiveness": self.fundamental_invasiveness,
            "gain_check_change": self.gain_check_change, "settle_time_s": self.settle_time_s,
            "rig_time_s": self.rig_time_s, "window_s": list(self.window_s),
            "newton_iterations": self.newton_iterations,
            "iterations": [it.summary() for it in self.iterations],
        }


@dataclasses.dataclass
class _Trial:
    """A set of references, excitation and gains to apply, and what the driver needs to measure it."""

    kind: str
    u: np.ndarray
    gain_factor: float
    label: str


class _Unknowns:
    """Layout of the unknown vector and of the residual (module docstring), and their scales."""

    def __init__(self, settings: CBCDriverSettings):
        self.s = settings
        self.n = settings.harmonics
        self.tails = settings.tails
        # unknowns: F, psi, first tail's harmonics 2..N (re, im), other tails' 1..N (re, im)
        self.size = 2 + 2 * (self.n - 1) + 2 * self.n * (len(self.tails) - 1)

    def slot(self, tail: str, k: int) -> int:
        """Index of the real part of tail's reference harmonic k (k >= 2 for the first tail)."""
        j = self.tails.index(tail)
        if j == 0:
            if k < 2:
                raise ValueError("the first tail's fundamental is (A, psi)")
            return 2 + 2 * (k - 2)
        return 2 + 2 * (self.n - 1) + 2 * self.n * (j - 1) + 2 * (k - 1)

    def references(self, u: np.ndarray, amplitude_ue: float) -> dict:
        """tail -> complex reference coefficients (harmonics 1 .. N)."""
        out = {}
        for j, tail in enumerate(self.tails):
            r = np.zeros(self.n, dtype=complex)
            for k in range(1, self.n + 1):
                if j == 0 and k == 1:
                    r[0] = amplitude_ue * np.exp(1j * u[1])
                else:
                    i = self.slot(tail, k)
                    r[k - 1] = u[i] + 1j * u[i + 1]
            out[tail] = r
        return out

    def residual(self, control: dict) -> np.ndarray:
        """(re, im) of every controlled tail's control harmonics 1 .. N, ue/s^2, in tail order."""
        return np.concatenate([np.column_stack([control[t].real, control[t].imag]).ravel() for t in self.tails])

    def with_responses(self, u: np.ndarray, responses: dict) -> np.ndarray:
        """``u`` with every reference coefficient except the first tail's fundamental set to the response's."""
        out = u.copy()
        for j, tail in enumerate(self.tails):
            for k in range(2 if j == 0 else 1, self.n + 1):
                i = self.slot(tail, k)
                out[i], out[i + 1] = responses[tail][k - 1].real, responses[tail][k - 1].imag
        return out

    def carried(self, jac: np.ndarray, old: np.ndarray, new: np.ndarray, old_amplitude: float,
                new_amplitude: float, parametric: bool) -> np.ndarray:
        """The Jacobian at unknowns ``old`` carried to the prediction ``new`` of the next point.

        The first tail's reference fundamental is ``R = A exp(i psi)``: the control's
        derivative along psi is ``(dC/dR) i R``, which turns and grows with R while dC/dR
        (a transfer function) changes slowly, so that column is multiplied, as a complex number
        per control harmonic, by ``R_new / R_old``; under parametric excitation the forcing is
        eta F u and its column turns with ``conj(R)``.
        """
        out = jac.copy()
        r_old = old_amplitude * np.exp(1j * old[1])
        r_new = new_amplitude * np.exp(1j * new[1])
        factors = {1: r_new / r_old}
        if parametric:
            factors[0] = np.conj(r_new / r_old)
        for col, factor in factors.items():
            z = (out[0::2, col] + 1j * out[1::2, col]) * factor
            out[0::2, col], out[1::2, col] = z.real, z.imag
        return out

    def scales(self, forcing_g: float, amplitude_ue: float) -> np.ndarray:
        """Scale of each unknown: F, 1 rad, A for each reference coefficient."""
        sc = np.full(self.size, amplitude_ue)
        sc[0] = forcing_g
        sc[1] = 1.0
        return sc

    def harmonic_mask(self) -> np.ndarray:
        """(rows, unknowns) True where a residual row and an unknown belong to the same harmonic.

        The quasi-Newton Jacobian is kept block-diagonal by harmonic: the feedback is linear
        and the plant's nonlinear coupling between harmonics is weak, while a full Jacobian
        measured from noisy windows would couple every harmonic to the noise of every other.
        """
        row_k = np.tile(np.repeat(np.arange(1, self.n + 1), 2), len(self.tails))
        col_k = np.ones(self.size, dtype=int)
        for tail in self.tails:
            for k in range(1, self.n + 1):
                if tail != self.tails[0] or k >= 2:
                    i = self.slot(tail, k)
                    col_k[i:i + 2] = k
        return row_k[:, None] == col_k[None, :]

    def fundamental_mask(self) -> np.ndarray:
        """The harmonic-1 block of :meth:`harmonic_mask`: the entries Broyden's update corrects.

        The harmonic blocks keep the feedback's gain ``Kp + i k w Kd``: the reference enters the
        control through it exactly, the plant's own answer at k w (above resonance) only changes
        it by the closed loop's T_k (about 15 % at 3 w here), so the chord iteration contracts;
        a secant there would also take the change that the fundamental's step caused in the
        response's harmonics (X_3 ~ A^3 exp(3 i psi)) for the effect of the harmonic's own step.
        """
        mask = self.harmonic_mask()
        row_k = np.tile(np.repeat(np.arange(1, self.n + 1), 2), len(self.tails))
        return mask & (row_k == 1)[:, None]

    def fundamental_rows(self) -> np.ndarray:
        """Residual rows of the tails' control fundamentals."""
        return np.concatenate([2 * self.n * j + np.arange(2) for j in range(len(self.tails))])

    def residual_noise(self, control: dict) -> np.ndarray:
        """Standard error of every residual row (the control fits' noise at that harmonic)."""
        return np.concatenate([np.repeat(control[t].standard_errors, 2) for t in self.tails])

    def fundamental_columns(self) -> list[int]:
        """Unknowns whose Jacobian columns are measured at the first point: F, psi, the other tails' fundamentals."""
        cols = [0, 1]
        for tail in self.tails[1:]:
            i = self.slot(tail, 1)
            cols += [i, i + 1]
        return cols

    def feedback_guess(self, derivative_gain: float, proportional_gain: float, omega: float) -> np.ndarray:
        """Jacobian guess: each reference coefficient passes to its control harmonic through Kp + i k w Kd."""
        jac = np.zeros((self.size, self.size))
        for j, tail in enumerate(self.tails):
            for k in range(1, self.n + 1):
                if j == 0 and k == 1:
                    continue
                col = self.slot(tail, k)
                row = 2 * self.n * j + 2 * (k - 1)
                d = proportional_gain + 1j * k * omega * derivative_gain
                jac[row:row + 2, col:col + 2] = [[d.real, -d.imag], [d.imag, d.real]]
        return jac


class ContinuationDriver:
    """The outer loop of a control-based continuation (module docstring).

    Parameters
    ----------
    settings : the run
    sample_period_ns : the rig's sample period
    start_ns : rig time of the first segment (the first sample the rig will run)
    first_segment_index : index of the first segment (0 when the driver is the only segment source)
    """

    def __init__(self, settings: CBCDriverSettings, sample_period_ns: int, start_ns: int = 0,
                 first_segment_index: int = 0):
        self.settings = settings
        self.period_ns = int(sample_period_ns)
        self._t_ns = int(start_ns)
        self._segment_index = first_segment_index
        self._layout = _Unknowns(settings)
        self._omega = 2.0 * math.pi * settings.response_frequency_hz
        self._grid = settings.amplitudes_ue()
        self.points: list[CBCPoint] = []
        self.done = False
        self._new_points: list[CBCPoint] = []
        self._rows: list = []
        self._window: tuple[int, int] | None = None
        self._trial: _Trial | None = None
        self._trial_start_ns = 0
        self._peak = [0.0, 0.0]
        self._program = self._run()
        self._pending: list[Segment] = []
        self._advance(None)

    # -- the sample stream --------------------------------------------------------------
    def segments(self) -> list[Segment]:
        """Segments to publish now (in order); empty until a window completes."""
        out, self._pending = self._pending, []
        return out

    def new_points(self) -> list[CBCPoint]:
        """Points finished since the last call (accepted or not)."""
        out, self._new_points = self._new_points, []
        return out

    def take(self, t_ns: int, strain_ue: Sequence[float], voltage_v: Sequence[float]) -> None:
        """One sample of both tails (strain, and the command that answered it), in stamp order."""
        if self._window is None or self.done:
            return
        start, end = self._window
        if t_ns < start:
            return
        if t_ns < end:
            self._rows.append((t_ns, strain_ue[0], strain_ue[1], voltage_v[0], voltage_v[1]))
            for i in (0, 1):
                self._peak[i] = max(self._peak[i], abs(float(voltage_v[i])))
        if t_ns >= end - self.period_ns:
            self._close_window()

    # -- windows ------------------------------------------------------------------------
    def _ns(self, seconds: float) -> int:
        return max(1, int(round(seconds * 1e9 / self.period_ns))) * self.period_ns

    def _segment(self, length_ns: int, forcing_g: float, stage: str, label: str, events: tuple = ()) -> Segment:
        s = self.settings
        start = self._t_ns
        phase = 2.0 * math.pi * math.fmod(s.frequency_hz * start * 1e-9, 1.0)
        info = StepInfo(len(self.points), len(self._grid), "cbc", stage, label, s.frequency_hz, forcing_g)
        seg = Segment(index=self._segment_index, start_ns=start, end_ns=start + length_ns,
                      output="exciter" if s.excitation == "primary" else "shaker", waveform="sine",
                      amplitude_g=forcing_g, frequency_hz=s.frequency_hz, phase_rad=phase,
                      tail_gain=tuple(s.exciter_gain) if s.excitation == "primary" else (1.0, 1.0),
                      events=events, step=info)
        self._segment_index += 1
        self._t_ns = seg.end_ns
        self._pending.append(seg)
        return seg

    def _events(self, trial: _Trial, amplitude_ue: float) -> tuple:
        s = self.settings
        refs = self._layout.references(trial.u, amplitude_ue)
        events = []
        for tail in s.tails:
            params = [("law", "cbc"), ("cbc.frequency_hz", s.response_frequency_hz),
                      ("cbc.proportional_gain_per_s2", s.proportional_gain_per_s2 * trial.gain_factor),
                      ("cbc.derivative_gain_per_s", s.derivative_gain_per_s * trial.gain_factor)]
            for k in range(1, CBC_HARMONICS + 1):
                c = refs[tail][k - 1] if k <= s.harmonics else 0.0
                # r = Re(c exp(i k w t)) = Re(c) cos - Im(c) sin
                params += [(f"cbc.cos_{k}_ue", float(np.real(c))), (f"cbc.sin_{k}_ue", float(-np.imag(c)))]
            events.append(Event("controller", self._t_ns, tail, enabled=True, parameters=tuple(params)))
        return tuple(events)

    def _start_trial(self, trial: _Trial, amplitude_ue: float) -> None:
        self._trial = trial
        self._trial_start_ns = self._t_ns
        self._peak = [0.0, 0.0]
        self._segment(self._ns(self.settings.settle_s), float(trial.u[0]), "settle", trial.label,
                      self._events(trial, amplitude_ue))
        self._open_window(trial)

    def _open_window(self, trial: _Trial) -> None:
        seg = self._segment(self._ns(self.settings.measure_s), float(trial.u[0]), "measure", trial.label)
        self._window = (seg.start_ns, seg.end_ns)
        self._rows = []

    def _close_window(self) -> None:
        s = self.settings
        data = np.array(self._rows, dtype=float)
        self._rows = []
        start, end = self._window
        t = data[:, 0] * 1e-9
        f = s.response_frequency_hz
        response = tuple(fourier_fit(t, data[:, 1 + i], f, s.harmonics) for i in (0, 1))
        control = tuple(fourier_fit(t, data[:, 3 + i] * s.actuator_gain_ue_per_s2_v[i], f, s.harmonics)
                        for i in (0, 1))
        half = len(t) // 2
        settled = True
        for i in (0, 1):  # every tail, controlled or not (module docstring, Acceptance)
            a = fourier_fit(t[:half], data[:half, 1 + i], f, s.harmonics)
            b = fourier_fit(t[half:], data[half:, 1 + i], f, s.harmonics)
            change = abs(a.coefficients[0] - b.coefficients[0])
            sigma = math.hypot(a.standard_error, b.standard_error)
            settled = settled and bool(change <= max(s.steady_tolerance * abs(response[i].coefficients[0]),
                                                     4.0 * sigma))
        elapsed_ns = end - self._trial_start_ns
        if not settled and elapsed_ns + self._ns(s.measure_s) <= self._ns(s.max_settle_s):
            self._open_window(self._trial)
            return
        self._window = None
        m = WindowMeasurement(start * 1e-9, end * 1e-9, (start - self._trial_start_ns) * 1e-9, settled, response,
                              control, (self._peak[0], self._peak[1]))
        self._advance(m)

    def _advance(self, measurement: WindowMeasurement | None) -> None:
        try:
            request = self._program.send(measurement) if measurement is not None else next(self._program)
        except StopIteration:
            self._finish()
            return
        trial, amplitude = request
        self._start_trial(trial, amplitude)

    def _finish(self) -> None:
        self.done = True
        self._window = None
        events = tuple(Event("controller", self._t_ns, tail, enabled=False) for tail in self.settings.tails)
        info = StepInfo(len(self._grid), len(self._grid), "end", "run", "end of continuation")
        s = self.settings
        seg = Segment(index=self._segment_index, start_ns=self._t_ns, end_ns=OPEN_END,
                      output="exciter" if s.excitation == "primary" else "shaker", waveform="zero", events=events,
                      step=info)
        self._segment_index += 1
        self._pending.append(seg)

    # -- the continuation ---------------------------------------------------------------
    def _scale_force(self, forcing_g: float, amplitude_ue: float) -> float:
        s = self.settings
        if s.excitation == "primary":
            return forcing_g * s.exciter_force_ue_per_s2_per_g * max(s.exciter_gain)
        return s.parametric_gain_per_s2_g[tail_index(s.tails[0])] * forcing_g * amplitude_ue / 2.0

    def _control(self, m: WindowMeasurement) -> dict:
        return {t: m.control[tail_index(t)].coefficients for t in self.settings.tails}

    def _control_fits(self, m: WindowMeasurement) -> dict:
        return {t: m.control[tail_index(t)] for t in self.settings.tails}

    def _invasiveness(self, m: WindowMeasurement, forcing_g: float, amplitude_ue: float) -> dict:
        scale = self._scale_force(forcing_g, amplitude_ue)
        return {t: np.abs(m.control[tail_index(t)].coefficients) / scale for t in self.settings.tails}

    def _excess_invasiveness(self, m: WindowMeasurement, forcing_g: float, amplitude_ue: float) -> str | None:
        """Why the control is still invasive (None when it is not).

        The fundamentals must be below ``tolerance`` of the excitation force; a harmonic
        k >= 2 below ``harmonic_tolerance`` or within 3 standard errors of its fit (a harmonic
        the window cannot resolve from the noise is not counted against the point).
        """
        s = self.settings
        scale = self._scale_force(forcing_g, amplitude_ue)
        for t in s.tails:
            fit = m.control[tail_index(t)]
            for k, c in enumerate(fit.coefficients, start=1):
                tol = s.tolerance if k == 1 else s.harmonic_tolerance
                if abs(c) > (tol * scale if k == 1 else max(tol * scale, 3.0 * fit.standard_errors[k - 1])):
                    return (f"the {t} control's harmonic {k} is {abs(c) / scale:.2%} of the excitation force "
                            f"(accepted: {tol:.2%})")
        return None

    def _failure(self, m: WindowMeasurement) -> tuple[str, str] | None:
        s = self.settings
        for t in s.tails:
            i = tail_index(t)
            limit = s.voltage_limit_v[i]
            if m.peak_voltage_v[i] >= s.authority_fraction * limit:
                return "beyond_authority", (f"the {t} controller's command reached {m.peak_voltage_v[i]:.1f} V of its "
                                            f"{limit:g} V limit: the feedback cannot hold this orbit within the "
                                            "actuator's authority")
        if not m.settled:
            return "unsettled", (f"the response was still changing {m.end_s - m.start_s + m.settle_time_s:.1f} s "
                                 "after the reference update: the feedback does not hold the orbit")
        return None

    def _run(self) -> Iterator[tuple[_Trial, float]]:
        """The continuation as a coroutine: yields (trial, A), receives the trial's measurement."""
        s = self.settings
        lay = self._layout
        accepted: list[tuple[float, np.ndarray]] = []
        jac = None
        mask = lay.harmonic_mask()
        fundamental = lay.fundamental_mask()
        first_rows = lay.fundamental_rows()
        for index, amplitude in enumerate(self._grid):
            u = self._predict(accepted, amplitude)
            point_start = self._t_ns
            iterations: list[CBCIteration] = []
            outcome = None
            scale = self._scale_force(u[0], amplitude)

            def trial(kind, vector, gain_factor=1.0, label=""):
                text = f"A {amplitude:g} ue, {label or kind} {len(iterations) + 1}"
                m = yield _Trial(kind, vector.copy(), gain_factor, text), amplitude
                it = CBCIteration(kind, float(vector[0]), float(vector[1]), lay.references(vector, amplitude), m,
                                  self._invasiveness(m, vector[0], amplitude))
                iterations.append(it)
                return m

            m = yield from trial("newton", u)
            outcome = self._failure(m)
            if outcome is None and jac is None:
                # First point: the references other than the first tail's fundamental start as what the
                # tails did (the fixed-point guess r <- x), then the Jacobian is measured around that.
                u = lay.with_responses(u, {t: m.response[tail_index(t)].coefficients for t in s.tails})
                m = yield from trial("newton", u)
                outcome = self._failure(m)
            residual = lay.residual(self._control(m))

            def probe(columns, base, base_residual):
                """Measure the Jacobian's columns ``columns`` by finite differences around ``base``."""
                steps = lay.scales(base[0], amplitude) * s.jacobian_step
                for col in columns:
                    shifted = base.copy()
                    shifted[col] += steps[col]
                    mp = yield from trial("probe", shifted)
                    failure = self._failure(mp)
                    if failure is not None:
                        return failure
                    jac[:, col] = mask[:, col] * (lay.residual(self._control(mp)) - base_residual) / steps[col]
                return None

            if outcome is None and jac is None:
                jac = lay.feedback_guess(s.derivative_gain_per_s, s.proportional_gain_per_s2, self._omega)
                outcome = yield from probe(lay.fundamental_columns(), u, residual)
            newton = 1
            while outcome is None:
                excess = self._excess_invasiveness(m, u[0], amplitude)
                if excess is None:
                    break
                if newton >= s.max_iterations:
                    outcome = ("not_converged", f"after {newton} iterations {excess}")
                    break
                du = self._newton_step(jac, residual, u, amplitude)
                u_new = u + du
                m_new = yield from trial("newton", u_new)
                newton += 1
                outcome = self._failure(m_new)
                if outcome is not None:
                    break
                residual_new = lay.residual(self._control(m_new))
                noise = lay.residual_noise(self._control_fits(m_new))
                self._broyden(jac, fundamental, du, residual_new - residual, lay.scales(u[0], amplitude), noise)
                # A step that left much of a residual well above the tolerance: the Jacobian is stale.
                stalled = (np.linalg.norm(residual_new[first_rows]) >
                           max(s.jacobian_refresh_ratio * np.linalg.norm(residual[first_rows]),
                               3.0 * s.tolerance * scale))
                u, m, residual = u_new, m_new, residual_new
                if stalled and self._excess_invasiveness(m, u[0], amplitude) is not None:
                    outcome = yield from probe((0, 1), u, residual)
            change = None
            if outcome is None and s.gain_check:
                mg = yield from trial("gain_check", u, 2.0)
                outcome = self._failure(mg)
                if outcome is None:
                    first = tail_index(s.tails[0])
                    a0, a1 = m.response[first].coefficients[0], mg.response[first].coefficients[0]
                    change = float(abs(abs(a1) - abs(a0)) / abs(a0))
                    sigma = math.hypot(m.response[first].standard_error, mg.response[first].standard_error)
                    if abs(abs(a1) - abs(a0)) > max(s.gain_check_tolerance * abs(a0), 4.0 * sigma):
                        outcome = ("invasive", f"doubling the feedback gains changed the amplitude by {change:.3%}")
            point = self._point(index, amplitude, u, m, iterations, outcome, change, point_start, newton, scale)
            self.points.append(point)
            self._new_points.append(point)
            if point.accepted:
                accepted.append((amplitude, u.copy()))
                if index + 1 < len(self._grid):
                    following = self._grid[index + 1]
                    jac = lay.carried(jac, u, self._predict(accepted, following), amplitude, following,
                                      s.excitation == "parametric")
            elif s.on_failure == "stop":
                return

    def _point(self, index, amplitude, u, m, iterations, outcome, change, point_start, newton, scale) -> CBCPoint:
        status, reason = outcome if outcome is not None else ("accepted", "")
        first = tail_index(self.settings.tails[0])
        x1 = m.response[first].coefficients[0]
        phase = float(np.angle(x1))
        inv = self._invasiveness(m, u[0], amplitude)
        return CBCPoint(
            index=index, reference_amplitude_ue=amplitude, status=status, reason=reason,
            amplitude_ue=(m.response[0].amplitude(1), m.response[1].amplitude(1)), forcing_g=float(u[0]),
            phase_rad=phase, invasiveness={t: float(np.max(v)) for t, v in inv.items()},
            fundamental_invasiveness={t: float(v[0]) for t, v in inv.items()}, gain_check_change=change,
            iterations=tuple(iterations), settle_time_s=m.settle_time_s,
            rig_time_s=(self._t_ns - point_start) * 1e-9, window_s=(m.start_s, m.end_s), newton_iterations=newton)

    def _predict(self, accepted: list, amplitude: float) -> np.ndarray:
        s = self.settings
        if not accepted:
            u = np.zeros(self._layout.size)
            u[0], u[1] = s.initial_forcing_g, s.initial_phase_rad
            return u
        a1, u1 = accepted[-1]
        if len(accepted) == 1:
            u = u1.copy()
            u[2:] *= amplitude / a1
            return u
        if len(accepted) == 2:
            a0, u0 = accepted[-2]
            return u1 + (amplitude - a1) / (a1 - a0) * (u1 - u0)
        # quadratic (Lagrange) through the last three points
        (a0, u0), (a1, u1), (a2, u2) = accepted[-3:]
        w0 = (amplitude - a1) * (amplitude - a2) / ((a0 - a1) * (a0 - a2))
        w1 = (amplitude - a0) * (amplitude - a2) / ((a1 - a0) * (a1 - a2))
        w2 = (amplitude - a0) * (amplitude - a1) / ((a2 - a0) * (a2 - a1))
        return w0 * u0 + w1 * u1 + w2 * u2

    def _newton_step(self, jac: np.ndarray, residual: np.ndarray, u: np.ndarray, amplitude: float) -> np.ndarray:
        s = self.settings
        try:
            du = np.linalg.solve(jac, -residual)
        except np.linalg.LinAlgError:
            du = np.linalg.lstsq(jac, -residual, rcond=None)[0]
        limits = s.max_step * self._layout.scales(u[0], amplitude)
        limits[1] = 0.3
        ratio = float(np.max(np.abs(du) / limits))
        return du / ratio if ratio > 1.0 else du

    @staticmethod
    def _broyden(jac: np.ndarray, mask: np.ndarray, du: np.ndarray, dr: np.ndarray, scales: np.ndarray,
                 noise: np.ndarray) -> None:
        """Schubert's sparse Broyden update of each row in the scaled unknowns, keeping ``mask``'s pattern.

        A row whose change is within 10 standard errors of its fits is left alone (its
        secant would be noise).
        """
        w = du / scales
        for i in range(jac.shape[0]):
            wi = np.where(mask[i], w, 0.0)
            norm = float(wi @ wi)
            if norm == 0.0 or abs(dr[i]) < 10.0 * math.sqrt(2.0) * noise[i]:
                continue
            jac[i] += (dr[i] - jac[i] @ du) * (wi / scales) / norm
