"""The rig's measurement chain: strain-gage bridges, the acquisition low-pass, the accelerometer.

Strain gages are read in a quarter bridge through a conditioning amplifier
(eq 7.40)::

    strain = 4 V_out / (V_exc G_amp GF)          (strain dimensionless; x 1e6 for ue)

with V_exc = 10 V, G_amp = 1000 and GF = 2.12, so 1 V of conditioner output
is 188.7 ue (the dissertation's "0.33 V = 62 ue"). Noise is added in volts at
the conditioner output, the output clips at the amplifier's full scale, and
every channel then passes the multichannel 100 Hz low-pass the dissertation
used before acquisition (ch. 2.2). Its order is not reported; we model a
2nd-order Butterworth (configurable), whose phase lag at the tails' 9 Hz is
about 7 degrees -- a controller that differentiates the measured strain must
account for it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import signal

from .config import ConfigError, param, validate

__all__ = [
    "BridgeConfig",
    "LowPassConfig",
    "strain_to_bridge_voltage",
    "bridge_voltage_to_strain",
    "LowPassFilter",
    "StrainGageChannel",
    "AccelerometerChannel",
    "ForceChannel",
    "GaussianNoise",
    "STANDARD_GRAVITY_M_S2",
]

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


class GaussianNoise:
    """Seeded white Gaussian noise drawn in blocks (deterministic for a seed)."""

    _BLOCK = 4096

    def __init__(self, rms: float, rng: np.random.Generator):
        self.rms = rms
        self._rng = rng
        self._block = np.empty(0)
        self._i = 0

    def __call__(self) -> float:
        if self.rms == 0.0:
            return 0.0
        if self._i == len(self._block):
            self._block = (self.rms * self._rng.standard_normal(self._BLOCK)).tolist()
            self._i = 0
        value = self._block[self._i]
        self._i += 1
        return value


class StrainGageChannel:
    """True strain -> conditioner volts + noise -> clip -> low-pass -> measured strain (ue)."""

    def __init__(self, bridge: BridgeConfig, lowpass: LowPassConfig, sample_rate_hz: float, rng: np.random.Generator):
        self.bridge = bridge
        self._ue_per_v = bridge.ue_per_volt
        self._noise = GaussianNoise(bridge.noise_rms_v, rng)
        self._filter = LowPassFilter(lowpass, sample_rate_hz)
        self._full_scale = bridge.full_scale_v
        self.clipped_samples = 0

    def reset(self, strain_ue: float) -> None:
        """Settle the filter on a constant strain (the rig at rest before a run)."""
        self._filter.reset(strain_ue / self._ue_per_v)

    def __call__(self, strain_ue: float) -> float:
        volts = strain_ue / self._ue_per_v + self._noise()
        if volts > self._full_scale:
            volts = self._full_scale
            self.clipped_samples += 1
        elif volts < -self._full_scale:
            volts = -self._full_scale
            self.clipped_samples += 1
        return self._filter(volts) * self._ue_per_v


class AccelerometerChannel:
    """Base accelerometer on the shaker head: ab (g) + noise -> low-pass -> measured (g)."""

    def __init__(self, noise_rms_g: float, lowpass: LowPassConfig, sample_rate_hz: float, rng: np.random.Generator):
        self._noise = GaussianNoise(noise_rms_g, rng)
        self._filter = LowPassFilter(lowpass, sample_rate_hz)

    def __call__(self, accel_g: float) -> float:
        return self._filter(accel_g + self._noise())


class ForceChannel:
    """Measured excitation force on a tail (hammer load cell / exciter drive monitor), ue/s^2.

    Passed through the same acquisition filter as the strain, so that the
    ratio of the two (an FRF) carries no filter response.
    """

    def __init__(self, lowpass: LowPassConfig, sample_rate_hz: float):
        self._filter = LowPassFilter(lowpass, sample_rate_hz)

    def __call__(self, force: float) -> float:
        return self._filter(force)
