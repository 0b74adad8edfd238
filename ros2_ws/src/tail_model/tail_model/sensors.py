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

import numpy as np

from tail_common.acquisition import BridgeConfig, LowPassConfig, LowPassFilter

__all__ = ["GaussianNoise", "StrainGageChannel", "AccelerometerChannel", "ForceChannel"]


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
