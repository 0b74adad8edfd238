"""Configuration of one tail's controller: what is fixed at start, and what may change while it runs.

Two frozen, validated dataclasses (built strictly by
:func:`tail_common.config.from_mapping`, exposed as ROS parameters by the
node with :mod:`tail_common.ros.parameters`):

* :class:`ControllerSetup` -- fixed at start (read-only parameters): the
  tail's natural frequency and actuator gain, the safety limits, the PZT
  capacitance and the node's own timing. A running program can never loosen a
  safety limit.
* :class:`ControllerSettings` -- changeable while running (ROS parameters,
  the ``enable`` service, and ``controller`` events of the excitation
  program): the law, its gains, absorber damping and tuning, the velocity
  estimator and the frequency tracker.

Parameter names are the dotted field paths, e.g. ``law``,
``cubic_velocity.gain_s_per_ue2``, ``ppf.damping_ratio``,
``safety.voltage_limit_v``. Defaults that describe the tail (its
frequencies and actuator gain) come from the shipped plant parameter file
(:func:`default_setup`, :func:`default_settings`), so a controller started
with no parameters matches the simulated rig.

The rig's own facts -- its sample rate and the acquisition filter the strain
passed through -- are not settings of the controller: it takes them from the
rig description (:mod:`tail_common.rig_description`), the one place that
owns them, and designs its discrete laws and estimators for them.

Gains are in the model units of docs/model.md (forces in ue/s^2); each law
converts its force to volts through ``actuator_gain_ue_per_s2_v`` (see
:mod:`tail_controllers.laws`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Mapping

from tail_common.config import flatten, from_mapping, param, to_mapping, unflatten, validate
from tail_common.errors import ConfigError
from tail_common.parameters import PlantParameters

__all__ = [
    "LAW_NAMES",
    "TUNINGS",
    "VELOCITY_METHODS",
    "SafetySettings",
    "PowerSettings",
    "ControllerSetup",
    "VelocitySettings",
    "LinearVelocitySettings",
    "CubicVelocitySettings",
    "AbsorberSettings",
    "PPFSettings",
    "SaturationSettings",
    "TrackerSettings",
    "NEURAL_REFERENCES",
    "NeuralSettings",
    "CBC_HARMONICS",
    "CBCSettings",
    "ControllerSettings",
    "default_setup",
    "default_settings",
    "with_parameters",
    "setup_with_parameters",
    "pzt_capacitance_f",
]

#: Laws by the name the ``law`` parameter takes (implemented in :mod:`tail_controllers.laws`).
LAW_NAMES = ("zero", "linear_velocity", "cubic_velocity", "ppf", "saturation", "neural", "cbc")
#: Where an absorber's frequency comes from (see :mod:`tail_controllers.frequency_tracking`).
TUNINGS = ("fixed", "excitation", "estimated")
#: Velocity estimators (see :mod:`tail_controllers.velocity_estimation`).
VELOCITY_METHODS = ("lowpass", "observer")

#: Free relative permittivity eps33T / eps0 assumed for the control patches (PZT-5A class).
PZT_RELATIVE_PERMITTIVITY = 1800.0
VACUUM_PERMITTIVITY_F_PER_M = 8.8541878128e-12


def pzt_capacitance_f(length_m: float = 0.07, width_m: float = 0.035, thickness_m: float = 0.00019,
                      relative_permittivity: float = PZT_RELATIVE_PERMITTIVITY) -> float:
    """Capacitance of a PZT patch, C = eps33T A / t (F).

    The dissertation gives the patches' size (7 x 3.5 x 0.019 cm, chs. 3 and
    5) but not their material; a PZT-5A-class free permittivity of 1800 eps0
    gives 0.21 uF, the default ``power.capacitance_f``.
    """
    return relative_permittivity * VACUUM_PERMITTIVITY_F_PER_M * length_m * width_m / thickness_m


@dataclasses.dataclass(frozen=True, kw_only=True)
class SafetySettings:
    """Actuator limits applied after every law (see :mod:`tail_controllers.safety`)."""

    voltage_limit_v: float = param(200.0, description="PZT drive amplitude limit, +/- (at most the rig's "
                                   "max_pzt_voltage_v)", unit="V", gt=0.0)
    slew_limit_v_per_s: float = param(1.0e5, description="largest rate of change of the drive voltage (at most the "
                                      "rig's max_pzt_slew_v_per_s)", unit="V/s", gt=0.0)
    max_strain_ue: float = param(2000.0, description="a sample beyond +/- this (or NaN/inf) is invalid: zero command",
                                 unit="ue", gt=0.0)
    watchdog_timeout_s: float = param(1.0, description="wall time without strain after which the command ramps to 0 V "
                                      "at the slew limit", unit="s", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class PowerSettings:
    """Actuator power metering, P = V C dV/dt (see :mod:`tail_controllers.power`)."""

    capacitance_f: float = param(pzt_capacitance_f(), description="PZT capacitance C (7 x 3.5 x 0.019 cm patch)",
                                 unit="F", gt=0.0)
    window_s: float = param(1.0, description="window of the mean and peak power", unit="s", gt=0.0)
    publish_every_samples: int = param(20, description="publish the power every this many samples", ge=1)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerSetup:
    """Fixed at start (read-only parameters)."""

    natural_frequency_hz: float = param(description="w_i / 2 pi of this tail, the w_i of the PPF and saturation laws",
                                        unit="Hz", gt=0.0)
    actuator_gain_ue_per_s2_v: float = param(description="K_i: force per PZT volt, V = force / K_i",
                                             unit="ue/(s^2 V)", gt=0.0)
    safety: SafetySettings = param(default_factory=SafetySettings, description="actuator safety limits")
    power: PowerSettings = param(default_factory=PowerSettings, description="power metering")
    # 2 s: DDS discovery of the latched segments topic can take over 0.5 s on a loaded 2-core machine (a
    # CI run answered without the segment and lost the program's events); a rig without a generator pays
    # this once, at its first sample.
    segment_wait_s: float = param(2.0, description="wall time a sample waits for the excitation segment covering it",
                                  unit="s", gt=0.0)
    diagnostics_period_s: float = param(1.0, description="wall period of /diagnostics", unit="s", gt=0.0)
    realtime_priority: int = param(0, description="SCHED_FIFO priority of the node's threads (a real-time rig); "
                                   "0 = the default scheduler", ge=0, le=99)
    lock_memory: bool = param(False, description="lock the node's memory (mlockall; a real-time rig)")
    # A subscription matched after the first commands were published misses them (volatile QoS), and
    # discovery across processes can take seconds on a loaded machine: a recorder that must hold every
    # command is waited for before the controller subscribes to its strain, and so before the plant starts.
    min_command_subscribers: int = param(1, description="join the loop (subscribe to strain) only once this many "
                                         "subscriptions are matched to the command topic: the plant, and "
                                         "whoever must record every command", ge=1, le=16)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class VelocitySettings:
    """How the strain rate is estimated from the measured strain (it is not measured)."""

    method: str = param("observer", description="lowpass (the dissertation's) or observer", choices=VELOCITY_METHODS)
    design_frequency_hz: float = param(description="frequency at which gain and phase are exact", unit="Hz", gt=0.0)
    lowpass_corner_hz: float = param(1.0, description="lowpass: corner of the low-pass used as an integrator",
                                     unit="Hz", gt=0.0)
    dc_block_hz: float = param(0.5, description="lowpass: corner of the DC-blocking high-pass before it",
                               unit="Hz", gt=0.0)
    observer_frequency_hz: float = param(description="observer: model frequency sqrt(w_i^2 + k) / 2 pi",
                                         unit="Hz", gt=0.0)
    observer_bandwidth_hz: float = param(30.0, description="observer: natural frequency of the estimation error",
                                         unit="Hz", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class LinearVelocitySettings:
    """Linear velocity feedback, force -G u' (ch. 5)."""

    gain_per_s: float = param(5.0, description="G in the force -G u'; adds G/2 to the tail's damping rate mu",
                              unit="1/s", ge=0.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class CubicVelocitySettings:
    """Cubic velocity feedback, force -G u'^3 (chs. 3, 5)."""

    gain_s_per_ue2: float = param(1.0e-4, description="G in the force -G u'^3 (1e-4: the calibrated 3 g suppression)",
                                  unit="s/ue^2", ge=0.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class AbsorberSettings:
    """What the two second-order absorbers share: the filter's damping and tuning."""

    damping_ratio: float = param(description="zeta of the filter term 2 zeta w_f u_f'", ge=0.0, lt=1.0)
    tuning: str = param("excitation", description="fixed, excitation (generator) or estimated (from the strain)",
                        choices=TUNINGS)
    frequency_hz: float = param(
        description="filter frequency w_f / 2 pi with fixed tuning (and before a tracker locks)", unit="Hz", gt=0.0)
    detuning_rad_s: float = param(0.0, description="added to the tuned w_f", unit="rad/s")

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class PPFSettings(AbsorberSettings):
    """Positive position feedback (ch. 6): filter tuned to the response frequency."""

    gain: float = param(description="G in the force G w_i^2 u_f; the loop diverges above about 1", unit="-", ge=0.0)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SaturationSettings(AbsorberSettings):
    """Saturation (quadratic) absorber (ch. 7): filter tuned to half the response frequency."""

    gain: float = param(description="G in the force 4 G w_i u_f^2", unit="1/(s ue)", ge=0.0)


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrackerSettings:
    """Online estimate of the response frequency from the strain (zero crossings)."""

    band_low_hz: float = param(
        2.0, description="DC-blocking corner before crossing detection; lowest frequency accepted", unit="Hz", gt=0.0)
    band_high_hz: float = param(30.0, description="low-pass corner before crossing detection; highest accepted",
                                unit="Hz", gt=0.0)
    hysteresis_ue: float = param(0.5, description="a crossing counts after the signal has gone below -this",
                                 unit="ue", gt=0.0)
    periods: int = param(8, description="periods averaged", ge=1, le=1000)

    def __post_init__(self) -> None:
        validate(self)
        if not self.band_low_hz < self.band_high_hz:
            raise ConfigError(f"tracker.band_low_hz = {self.band_low_hz:g} must be below band_high_hz = "
                              f"{self.band_high_hz:g}")


#: Reference models a neurocontroller is trained for (see :mod:`tail_controllers.neuro_models`).
NEURAL_REFERENCES = ("zero", "oscillator")


@dataclasses.dataclass(frozen=True, kw_only=True)
class NeuralSettings:
    """Neurocontroller (ch. 4): which trained network runs (see :mod:`tail_controllers.laws.neural`)."""

    weights_file: str = param("", description="neural weight file of this tail; empty = the shipped one")
    reference: str = param("zero", description="reference model the network was trained for: zero or oscillator "
                           "(damping ratio 0.707)", choices=NEURAL_REFERENCES)

    def __post_init__(self) -> None:
        validate(self)


#: Harmonics of the control-based-continuation reference (each a cos and a sin coefficient parameter).
CBC_HARMONICS = 5


def _reference_coefficient(kind: str, k: int):
    return param(0.0, description=f"reference: coefficient of {kind}({k} w t), w = 2 pi frequency_hz, t rig time",
                 unit="ue")


@dataclasses.dataclass(frozen=True, kw_only=True)
class CBCSettings:
    """Control-based continuation (tail_controllers.laws.cbc): PD feedback on the error to a Fourier reference.

    The reference is ``r(t) = sum_k cos_k cos(k w t) + sin_k sin(k w t)`` in rig time
    (so a program's sine ``cos(2 pi f t)`` and the reference are phase-locked without a
    sync line); coefficients and gains are scalar parameters so that program
    ``controller`` events can set them at exact rig times (the continuation driver does).
    """

    frequency_hz: float = param(description="fundamental frequency w / 2 pi of the reference", unit="Hz", gt=0.0)
    proportional_gain_per_s2: float = param(
        300.0, description="Kp in the force Kp (r - u) + Kd (r' - u')", unit="1/s^2", ge=0.0)
    derivative_gain_per_s: float = param(
        20.0, description="Kd in the force Kp (r - u) + Kd (r' - u'); u' from the velocity estimator", unit="1/s",
        ge=0.0)
    cos_1_ue: float = _reference_coefficient("cos", 1)
    sin_1_ue: float = _reference_coefficient("sin", 1)
    cos_2_ue: float = _reference_coefficient("cos", 2)
    sin_2_ue: float = _reference_coefficient("sin", 2)
    cos_3_ue: float = _reference_coefficient("cos", 3)
    sin_3_ue: float = _reference_coefficient("sin", 3)
    cos_4_ue: float = _reference_coefficient("cos", 4)
    sin_4_ue: float = _reference_coefficient("sin", 4)
    cos_5_ue: float = _reference_coefficient("cos", 5)
    sin_5_ue: float = _reference_coefficient("sin", 5)

    def __post_init__(self) -> None:
        validate(self)

    def coefficients_ue(self) -> tuple[tuple[float, float], ...]:
        """((cos_k, sin_k) for k = 1 .. CBC_HARMONICS)."""
        return tuple((getattr(self, f"cos_{k}_ue"), getattr(self, f"sin_{k}_ue")) for k in range(1, CBC_HARMONICS + 1))


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerSettings:
    """Changeable while running (parameters, the enable service, program events)."""

    law: str = param("zero", description="control law (zero: open loop, answers 0 V)", choices=LAW_NAMES)
    enabled: bool = param(True, description="law output on (off: the law keeps running, 0 V is commanded)")
    transfer_time_s: float = param(0.1, description="bumpless transfer: ramp time of enable/disable and law changes",
                                   unit="s", ge=0.0)
    velocity: VelocitySettings = param(description="velocity estimation")
    linear_velocity: LinearVelocitySettings = param(default_factory=LinearVelocitySettings,
                                                    description="linear velocity feedback")
    cubic_velocity: CubicVelocitySettings = param(default_factory=CubicVelocitySettings,
                                                  description="cubic velocity feedback")
    ppf: PPFSettings = param(description="positive position feedback")
    saturation: SaturationSettings = param(description="saturation (quadratic) absorber")
    tracker: TrackerSettings = param(default_factory=TrackerSettings, description="response-frequency tracker")
    neural: NeuralSettings = param(default_factory=NeuralSettings, description="neurocontroller")
    cbc: CBCSettings = param(description="control-based continuation (PD tracking of a Fourier reference)")

    def __post_init__(self) -> None:
        validate(self)


def default_setup(tail: str, plant: PlantParameters) -> ControllerSetup:
    """Setup of ``tail``'s controller matching the plant parameters ``plant``."""
    p = plant.tail(tail)
    return ControllerSetup(natural_frequency_hz=p.natural_frequency_hz,
                           actuator_gain_ue_per_s2_v=p.actuator_gain_ue_per_s2_v)


def default_settings(tail: str, plant: PlantParameters) -> ControllerSettings:
    """Settings of ``tail``'s controller matching the plant.

    The observer models the tail with the other one held still,
    sqrt(w_i^2 + k); the velocity estimates are exact at that frequency (and
    compensate the rig's acquisition filter, which the core takes from the
    rig description). Absorbers default to the
    tail's frequency (PPF) and half of it (saturation), tracking the
    excitation generator. Default gains are the calibrated values of the
    README's Controllers section.
    """
    clamped_hz = plant.clamped_frequency_hz(tail)
    p = plant.tail(tail)
    velocity = VelocitySettings(design_frequency_hz=clamped_hz, observer_frequency_hz=clamped_hz)
    return ControllerSettings(
        velocity=velocity,
        ppf=PPFSettings(gain=0.1, damping_ratio=0.1, frequency_hz=p.natural_frequency_hz),
        saturation=SaturationSettings(gain=0.1, damping_ratio=0.2, frequency_hz=0.5 * p.natural_frequency_hz),
        cbc=CBCSettings(frequency_hz=p.natural_frequency_hz),
    )


def _normalise(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def setup_with_parameters(setup: ControllerSetup, changes: Mapping[str, Any]) -> ControllerSetup:
    """``setup`` with flat-named fields changed (before start), validated strictly."""
    flat = flatten(to_mapping(setup))
    for name, value in changes.items():
        if name not in flat:
            raise ConfigError(f"unknown controller setup parameter {name!r}; accepted: {', '.join(sorted(flat))}")
        flat[name] = _normalise(value)
    return from_mapping(ControllerSetup, unflatten(flat))


def with_parameters(settings: ControllerSettings, changes: Mapping[str, Any] | Iterable[tuple[str, Any]],
                    setup: ControllerSetup | None = None) -> ControllerSettings:
    """``settings`` with flat-named parameters changed, validated strictly.

    Raises :class:`ConfigError` (one line) for an unknown name, a read-only
    (setup) name, or a value of the wrong type or out of range.
    """
    pairs = list(changes.items()) if isinstance(changes, Mapping) else list(changes)
    flat = flatten(to_mapping(settings))
    fixed = set(flatten(to_mapping(setup))) if setup is not None else set()
    for name, value in pairs:
        if not isinstance(name, str):
            raise ConfigError(f"controller parameter name {name!r} must be a string")
        if name in fixed:
            raise ConfigError(f"controller parameter {name} is fixed at start (read-only); it cannot change while "
                              "running")
        if name not in flat:
            raise ConfigError(f"unknown controller parameter {name!r}; accepted: {', '.join(sorted(flat))}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"controller parameter {name} = {value!r} is not finite")
        flat[name] = _normalise(value)
    return from_mapping(ControllerSettings, unflatten(flat))
