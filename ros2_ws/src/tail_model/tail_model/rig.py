"""The simulated rig, one sample at a time: the core the plant node and the offline simulation share.

A :class:`RigSimulator` holds the tails' state at sample instant t_k and does
two things, in this order, at every sample:

1. :meth:`RigSimulator.measure` applies the plucks due at t_k, reads the
   sensors (strain gages, accelerometer, excitation force) and returns the
   :class:`Sample` that is published;
2. :meth:`RigSimulator.advance` takes the actuator voltages that answer that
   sample and integrates over [t_k, t_k+1) with them held (the DSP's
   sample-and-hold), the excitation following its segment exactly.

Everything random is drawn from one seeded generator in a fixed order, so a
configuration and seed give bit-identical samples on any machine, whether
driven by the node graph in lockstep or by :func:`tail_model.simulation.simulate`.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import pathlib
import secrets

import numpy as np

from tail_common.acquisition import BridgeConfig, LowPassConfig, check_sample_rate_hz, sample_period_ns
from tail_common.config import from_mapping, load_document, param, validate
from tail_common.errors import ConfigError, EscapeFault
from tail_common.parameters import TAILS, PlantParameters, tail_index
from tail_common.resources import package_config_path
from tail_common.rig_description import RigDescription
from tail_common.segments import Segment, hammer_force, hammer_impulse, segment_forcing

from .integrator import minimum_rate_hz, rk4_step
from .model import ModelCoefficients, escape_limits_ue
from .sensors import AccelerometerChannel, ForceChannel, StrainGageChannel

__all__ = ["RigConfig", "Sample", "RigSimulator", "load_rig_config", "describe", "new_session_id"]


@dataclasses.dataclass(frozen=True)
class RigConfig:
    """How the rig is run and measured (not the identified model: see PlantParameters)."""

    sample_rate_hz: float = param(
        2000.0, description="acquisition and control sample rate (the DSP ran at 0.5 ms)", unit="Hz", gt=0.0
    )
    integrator_substeps: int = param(1, description="RK4 steps per sample", ge=1, le=64)
    seed: int = param(0, description="seed of the measurement noise", ge=0)
    clamped_tail: str = param(
        "none", description="tail held fixed to identify the other alone (ch. 2.4.3)", choices=("none",) + TAILS
    )
    initial_strain_ue: tuple[float, ...] = param((0.0, 0.0), description="(right, left) strain at t = 0", unit="ue")
    initial_velocity_ue_per_s: tuple[float, ...] = param(
        (0.0, 0.0), description="(right, left) strain rate at t = 0", unit="ue/s"
    )
    escape_margin: float = param(
        1.25, description="a tail past this multiple of its well edge has escaped", unit="-", gt=1.0, le=10.0
    )
    max_base_accel_g: float = param(
        10.0, description="shaker limit (the plant clips beyond it); sets the stiffest mode for the step-size check",
        unit="g", gt=0.0
    )
    max_pzt_voltage_v: float = param(
        200.0, description="PZT amplifier output limit, +/- (the plant clips beyond it)", unit="V", gt=0.0
    )
    max_pzt_slew_v_per_s: float = param(
        1.0e5, description="PZT amplifier slew limit (the plant slew-limits per sample beyond it)", unit="V/s", gt=0.0
    )
    strain_gage: BridgeConfig = param(default_factory=BridgeConfig, description="strain-gage channels")
    acquisition_filter: LowPassConfig = param(default_factory=LowPassConfig, description="anti-aliasing filter")
    accelerometer_noise_rms_g: float = param(0.002, description="base accelerometer noise", unit="g", ge=0.0)

    def __post_init__(self) -> None:
        validate(self)
        for name in ("initial_strain_ue", "initial_velocity_ue_per_s"):
            if len(getattr(self, name)) != 2:
                raise ConfigError(f"{name} must list two values (right, left), got {getattr(self, name)!r}")
        check_sample_rate_hz(self.sample_rate_hz)

    @property
    def clamped(self) -> tuple[str, ...]:
        """Tails held fixed (empty or one name)."""
        return () if self.clamped_tail == "none" else (self.clamped_tail,)

    @property
    def sample_period_ns(self) -> int:
        """Sample period, exact, in ns."""
        return sample_period_ns(self.sample_rate_hz)

    def check_against(self, params: PlantParameters) -> None:
        """Refuse an integration rate the model cannot be held stable and faithful at."""
        needed = minimum_rate_hz(params, self.max_base_accel_g)
        rate = self.sample_rate_hz * self.integrator_substeps
        if rate < needed:
            raise ConfigError(
                f"sample_rate_hz x integrator_substeps = {rate:g} Hz is too slow for RK4 on this model "
                f"(stiffest mode with a {self.max_base_accel_g:g} g shaker); accepted: "
                f"sample_rate_hz x integrator_substeps >= {math.ceil(needed)} Hz"
            )


def new_session_id() -> str:
    """A fresh session id (64 random bits, hex, after an ``s``): names one run of the rig.

    The letter keeps the id text wherever it is passed as a ROS parameter (``-p session_id:=...``):
    bare hex digits could read as an integer or a float (``12e4...``).
    """
    return "s" + secrets.token_hex(8)


def describe(config: RigConfig, session_id: str, source: str = "plant_simulator",
             started_unix_ns: int = 0) -> RigDescription:
    """The rig description (:mod:`tail_common.rig_description`) of a simulated rig run with ``config``."""
    gage = config.strain_gage
    return RigDescription(
        session_id=session_id,
        source=source,
        sample_rate_hz=config.sample_rate_hz,
        acquisition_filter=config.acquisition_filter,
        strain_full_scale_ue=gage.full_scale_v * gage.ue_per_volt,
        clamped_tail=config.clamped_tail,
        max_base_accel_g=config.max_base_accel_g,
        max_pzt_voltage_v=config.max_pzt_voltage_v,
        max_pzt_slew_v_per_s=config.max_pzt_slew_v_per_s,
        session_started_unix_ns=started_unix_ns,
    )


def load_rig_config(path: str | pathlib.Path | None = None) -> RigConfig:
    """Read a rig file (every field present) or the shipped default."""
    if path is None:
        path = package_config_path("tail_model", __file__, "rig.yaml")
    try:
        return from_mapping(RigConfig, load_document(path))
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def _peak_g(seg: Segment) -> float:
    """Largest base acceleration a shaker segment asks for, g."""
    if seg.waveform == "sine":
        return abs(seg.amplitude_g)
    if seg.waveform == "samples":
        return max((abs(x) for ch in seg.samples_g for x in ch), default=0.0)
    return 0.0


def _clipped_base(forcing, limit_g: float):
    """``forcing`` with the base acceleration clipped to +/- ``limit_g`` (the shaker cannot give more)."""

    def clipped(t):
        ab, d1, d2 = forcing(t)
        return (limit_g if ab > limit_g else -limit_g if ab < -limit_g else ab), d1, d2

    return clipped


@dataclasses.dataclass(frozen=True)
class Sample:
    """What the rig measures at sample ``k`` (time ``t_ns``).

    Strains are the measured gage strains (ue, noisy, filtered), forces the
    measured direct excitation on each tail (ue/s^2: exciter PZT plus hammer),
    ``base_accel_g`` the accelerometer on the shaker head.
    """

    k: int
    t_ns: int
    strain_ue: tuple[float, float]
    excitation_force_ue_per_s2: tuple[float, float]
    base_accel_g: float


class RigSimulator:
    """The twin-tail rig at sample resolution; see the module docstring for the protocol."""

    def __init__(self, params: PlantParameters, config: RigConfig):
        config.check_against(params)
        self.params = params
        self.config = config
        self.coefficients = ModelCoefficients.from_parameters(params, config.clamped)
        self.escape_limits_ue = escape_limits_ue(params, config.escape_margin)
        self.period_ns = config.sample_period_ns
        self.substep_s = 1.0 / (config.sample_rate_hz * config.integrator_substeps)
        self.k = 0
        u = list(config.initial_strain_ue)
        v = list(config.initial_velocity_ue_per_s)
        for name in config.clamped:
            i = tail_index(name)
            u[i] = v[i] = 0.0
        self.state = (float(u[0]), float(v[0]), float(u[1]), float(v[1]))
        rng = np.random.default_rng(config.seed)
        fs = config.sample_rate_hz
        self._strain = [StrainGageChannel(config.strain_gage, config.acquisition_filter, fs, rng) for _ in TAILS]
        for channel, strain in zip(self._strain, (self.state[0], self.state[2])):
            channel.reset(strain)
        self._force = [ForceChannel(config.acquisition_filter, fs) for _ in TAILS]
        self._accel = AccelerometerChannel(config.accelerometer_noise_rms_g, config.acquisition_filter, fs, rng)
        self._actuator_gain = (params.right.actuator_gain_ue_per_s2_v, params.left.actuator_gain_ue_per_s2_v)
        self._segments: collections.deque[Segment] = collections.deque()
        self._next_index = 0
        self._plucks: collections.deque = collections.deque()
        self._pulses: list = []  # hammer events whose pulse may still act
        self._forcing_segment: Segment | None = None
        self._forcing = None
        self.fault: EscapeFault | None = None
        self.excitation_hold = False  # True while extrapolating the last segment (generator lost)
        #: Segments whose shaker amplitude exceeded ``max_base_accel_g`` (their base acceleration is clipped).
        self.limited_segments = 0

    # -- time ---------------------------------------------------------------------------
    @property
    def t_ns(self) -> int:
        """Current sample time, ns."""
        return self.k * self.period_ns

    @property
    def t_s(self) -> float:
        """Current sample time, s."""
        return self.k * self.period_ns * 1e-9

    # -- excitation ---------------------------------------------------------------------
    def push_segment(self, segment: Segment) -> None:
        """Queue the next excitation segment; segments must arrive in order, without gaps."""
        if segment.index < self._next_index:
            return  # a resent segment we already have
        if segment.index != self._next_index:
            raise ConfigError(
                f"excitation segment {segment.index} arrived before segment {self._next_index}; "
                "the generator must publish segments in order"
            )
        self._next_index += 1
        self._segments.append(segment)
        for event in segment.events:
            (self._plucks if event.kind == "pluck" else self._pulses).append(event)

    def needs_segment(self) -> bool:
        """True if no queued segment covers the current sample and the plant must wait for one.

        False while :meth:`hold_excitation` is in force.
        """
        self._drop_finished_segments()
        if self._segments and self._segments[0].covers(self.t_ns):
            return False
        return not self.excitation_hold

    def hold_excitation(self) -> None:
        """The generator is lost: keep producing the last segment's signal until a new one arrives."""
        self.excitation_hold = True

    def _drop_finished_segments(self) -> None:
        t = self.t_ns
        while len(self._segments) > 1 and self._segments[1].start_ns <= t:
            self._segments.popleft()
        if self._segments and self._segments[0].covers(t):
            self.excitation_hold = False

    def current_segment(self) -> Segment | None:
        """The segment that applies at the current sample (None before the first)."""
        self._drop_finished_segments()
        return self._segments[0] if self._segments else None

    def _excitation(self):
        seg = self.current_segment()
        if seg is None:
            return lambda t: (0.0, 0.0, 0.0)
        if seg is not self._forcing_segment or seg.waveform == "samples":
            t_step = self.t_ns
            if seg.waveform == "samples" and not seg.covers(t_step):
                t_step = seg.start_ns + (len(seg.samples_g[0]) - 1) * seg.sample_period_ns  # hold the last value
            forcing = segment_forcing(seg, self.params.exciter_force_ue_per_s2_per_g, t_step)
            if seg.output == "shaker" and _peak_g(seg) > self.config.max_base_accel_g:
                forcing = _clipped_base(forcing, self.config.max_base_accel_g)
                if seg is not self._forcing_segment:
                    self.limited_segments += 1
            self._forcing = forcing
            self._forcing_segment = seg
        return self._forcing

    # -- the two halves of a sample -----------------------------------------------------
    def measure(self) -> Sample:
        """Apply plucks due now, then read every sensor at t_k."""
        t_ns = self.t_ns
        while self._plucks and self._plucks[0].t_ns <= t_ns:
            event = self._plucks.popleft()
            i = tail_index(event.tail)
            if event.tail not in self.config.clamped:
                state = list(self.state)
                state[2 * i] = float(event.strain_ue)
                state[2 * i + 1] = float(event.velocity_ue_per_s)
                self.state = tuple(state)
        t = t_ns * 1e-9
        ab, d1, d2 = self._excitation()(t)
        h1, h2 = self._hammer_measured(t)
        u1, _, u2, _ = self.state
        return Sample(
            k=self.k,
            t_ns=t_ns,
            strain_ue=(self._strain[0](u1), self._strain[1](u2)),
            excitation_force_ue_per_s2=(self._force[0](d1 + h1), self._force[1](d2 + h2)),
            base_accel_g=self._accel(ab),
        )

    def _hammer_measured(self, t: float) -> tuple[float, float]:
        """Hammer force as the load cell reports it at t: its mean over the sample interval centred on t.

        A pulse of a few samples would lose its area if sampled at instants
        (2 ms at 0.5 ms samples: about 5 % of an FRF's scale); averaging it
        over the interval is an ideal anti-aliasing pre-filter for the pulse,
        keeps its impulse exactly and adds no delay.
        """
        f = [0.0, 0.0]
        half = 0.5 * self.period_ns * 1e-9
        for event in self._pulses:
            f[tail_index(event.tail)] += hammer_impulse(event, t - half, t + half) / (2.0 * half)
        return f[0], f[1]

    def _hammer(self, t: float) -> tuple[float, float]:
        f = [0.0, 0.0]
        for event in self._pulses:
            f[tail_index(event.tail)] += hammer_force(event, t)
        return f[0], f[1]

    def advance(self, voltage_v: tuple[float, float]) -> None:
        """Integrate [t_k, t_k+1) with the voltages held; raises :class:`EscapeFault` if a tail escapes."""
        if self.fault is not None:
            raise self.fault
        excitation = self._excitation()
        c1 = self._actuator_gain[0] * voltage_v[0]
        c2 = self._actuator_gain[1] * voltage_v[1]
        t0 = self.t_s
        end = t0 + self.period_ns * 1e-9
        self._pulses = [e for e in self._pulses if e.t_ns * 1e-9 + e.duration_s >= t0]
        if self._pulses:
            hammer = self._hammer

            def forcing(t):
                ab, d1, d2 = excitation(t)
                h1, h2 = hammer(t)
                return ab, d1 + h1 + c1, d2 + h2 + c2
        else:

            def forcing(t):
                ab, d1, d2 = excitation(t)
                return ab, d1 + c1, d2 + c2

        state = self.state
        h = self.substep_s
        c = self.coefficients
        for j in range(self.config.integrator_substeps):
            state = rk4_step(c, t0 + j * h, h, state, forcing)
        lim1, lim2 = self.escape_limits_ue
        if not (abs(state[0]) <= lim1 and abs(state[2]) <= lim2):
            tail = "right" if not abs(state[0]) <= lim1 else "left"
            value = state[0] if tail == "right" else state[2]
            self.fault = EscapeFault(end, tail, value if math.isfinite(value) else math.inf,
                                     lim1 if tail == "right" else lim2)
            raise self.fault
        self.state = state
        self.k += 1

    @property
    def clipped_samples(self) -> int:
        """Samples at which a strain channel clipped at the conditioner's full scale."""
        return sum(ch.clipped_samples for ch in self._strain)
