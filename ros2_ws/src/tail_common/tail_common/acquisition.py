"""What the rig's acquisition does to a signal: the strain-gage bridge (eq 7.40) and the anti-aliasing low-pass.

The contract's half of the measurement chain, shared by the simulator (which
adds noise and clipping, :mod:`tail_model.sensors`), the controllers (which
compensate the acquisition filter's lag in their velocity estimates) and the
identification (which compensates its gain and phase). Strain gages are read
in a quarter bridge through a conditioning amplifier (eq 7.40)::

    strain = 4 V_out / (V_exc G_amp GF)          (strain dimensionless; x 1e6 for ue)

with V_exc = 10 V, G_amp = 1000 and GF = 2.12, so 1 V of conditioner output
is 188.7 ue (the dissertation's "0.33 V = 62 ue"). Every channel passes the
multichannel 100 Hz low-pass the dissertation used before acquisition
(ch. 2.2); its order is not reported, we model a 2nd-order Butterworth
(configurable), whose phase lag at the tails' 9 Hz is about 7 degrees.

The sample rate's one check (:func:`check_sample_rate_hz`) is here too:
stamps are exact integer nanoseconds, so a rate must divide 1e9.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import signal

from .config import param, validate
from .errors import ConfigError

__all__ = [
    "BridgeConfig",
    "LowPassConfig",
    "strain_to_bridge_voltage",
    "bridge_voltage_to_strain",
    "LowPassFilter",
    "STANDARD_GRAVITY_M_S2",
    "check_sample_rate_hz",
    "sample_period_ns",
]


def check_sample_rate_hz(rate_hz: float, name: str = "sample_rate_hz") -> float:
    """``rate_hz`` if it is a valid sample rate (> 0, a whole number of ns per sample), else ConfigError."""
    if not rate_hz > 0.0:
        raise ConfigError(f"{name} = {rate_hz!r} must be > 0 Hz")
    period_ns = 1e9 / rate_hz
    if period_ns != round(period_ns):
        raise ConfigError(
            f"{name} = {rate_hz:g} gives a sample period that is not a whole number of nanoseconds (stamps must "
            "be exact); accepted: rates dividing 1e9, e.g. 500, 1000, 2000, 4000, 5000")
    return rate_hz


def sample_period_ns(rate_hz: float) -> int:
    """The exact sample period of a rate accepted by :func:`check_sample_rate_hz`, ns."""
    return int(round(1e9 / check_sample_rate_hz(rate_hz)))


#: m/s^2 per g (ISO 80000-3), for publishing accelerations in SI units.
STANDARD_GRAVITY_M_S2 = 9.80665


@dataclasses.dataclass(frozen=True)
class BridgeConfig:
    """Quarter-bridge strain-gage channel (eq 7.40)."""

    excitation_v: float = param(10.0, description="bridge excitation voltage", unit="V", gt=0.0)
    amplifier_gain: float = param(1000.0, description="conditioning amplifier gain", unit="V/V", gt=0.0)
    gage_factor: float = param(2.12, description="gage factor GF", unit="-", gt=0.0)
    noise_rms_v: float = param(
        1e-3, description="white noise at the conditioner output (1 mV = 0.19 ue)", unit="V", ge=0.0
    )
    full_scale_v: float = param(10.0, description="conditioner output clips at +/- this", unit="V", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def ue_per_volt(self) -> float:
        """Microstrain per volt of conditioner output."""
        return 4.0e6 / (self.excitation_v * self.amplifier_gain * self.gage_factor)


@dataclasses.dataclass(frozen=True)
class LowPassConfig:
    """Acquisition anti-aliasing filter applied to every measured channel."""

    cutoff_hz: float = param(100.0, description="-3 dB frequency (dissertation: 100 Hz)", unit="Hz", gt=0.0)
    order: int = param(2, description="Butterworth order; 0 disables the filter", ge=0, le=8)

    def __post_init__(self) -> None:
        validate(self)


def strain_to_bridge_voltage(strain_ue, bridge: BridgeConfig):
    """Conditioner output (V) for a strain (ue), the inverse of eq 7.40."""
    return strain_ue / bridge.ue_per_volt


def bridge_voltage_to_strain(voltage_v, bridge: BridgeConfig):
    """Strain (ue) for a conditioner output (V), eq 7.40."""
    return voltage_v * bridge.ue_per_volt


class LowPassFilter:
    """Discrete Butterworth low-pass, filtered one sample at a time.

    Designed with ``scipy.signal.butter`` (bilinear transform, pre-warped at
    the cutoff) as second-order sections run in transposed direct form II in
    plain floats, so a per-sample call costs microseconds and is
    deterministic. ``order = 0`` passes samples through unchanged.
    """

    def __init__(self, config: LowPassConfig, sample_rate_hz: float):
        self.config = config
        self.sample_rate_hz = sample_rate_hz
        if config.order == 0:
            self.sos = np.zeros((0, 6))
        else:
            if not config.cutoff_hz < 0.5 * sample_rate_hz:
                raise ConfigError(
                    f"acquisition_filter.cutoff_hz = {config.cutoff_hz:g} must be below the Nyquist "
                    f"frequency {0.5 * sample_rate_hz:g} Hz of sample_rate_hz = {sample_rate_hz:g}"
                )
            self.sos = signal.butter(config.order, config.cutoff_hz, fs=sample_rate_hz, output="sos")
        self._sections = [tuple(float(x) for x in row) for row in self.sos]
        self._state = [[0.0, 0.0] for _ in self._sections]

    def reset(self, value: float = 0.0) -> None:
        """Set the filter to the steady state of a constant input ``value``."""
        x = value
        for s, (b0, b1, b2, _a0, a1, a2) in zip(self._state, self._sections):
            # Steady state of transposed DF-II for constant input x, output y.
            y = x * (b0 + b1 + b2) / (1.0 + a1 + a2)
            s[1] = b2 * x - a2 * y
            s[0] = b1 * x - a1 * y + s[1]
            x = y

    def __call__(self, x: float) -> float:
        """Filter one sample."""
        for s, (b0, b1, b2, _a0, a1, a2) in zip(self._state, self._sections):
            y = b0 * x + s[0]
            s[0] = b1 * x - a1 * y + s[1]
            s[1] = b2 * x - a2 * y
            x = y
        return x

    def frequency_response(self, frequency_hz):
        """Complex gain at ``frequency_hz`` (array), for compensating gain and phase."""
        if self.config.order == 0:
            return np.ones_like(np.asarray(frequency_hz, dtype=float), dtype=complex)
        _, h = signal.sosfreqz(self.sos, worN=np.atleast_1d(frequency_hz), fs=self.sample_rate_hz)
        return h
