"""The real rig's calibration: raw target volts <-> engineering units, and its hardware limits (ROS-free).

One YAML file (the ROS 2 parameter-file layout or a plain mapping, :func:`tail_common.config.load_document`)
describes the rig behind a target, every field present, validated once (:func:`load_calibration`: a
one-line :class:`~tail_common.errors.ConfigError` naming the file, the field and the accepted range):

* the strain gages' quarter bridge of eq 7.40 -- gage factor, bridge excitation, conditioning amplifier
  gain, the conditioner's full scale (:class:`tail_common.acquisition.BridgeConfig`; the equation itself is
  :func:`tail_common.acquisition.bridge_voltage_to_strain`, not repeated here);
* the base accelerometer's sensitivity (V/g) and the excitation-force monitors' scale (ue/s^2 per V);
* the PZT amplifiers' gain (V at the PZT per V at the DAC) and the DAC's full scale;
* the hardware limits of the PZT drive (largest voltage and slew at the PZT, enforced by the bridge's
  :class:`tail_common.actuator_limits.ActuatorLimiter` whatever a controller or a parameter asks for);
* the rig facts the description publishes that only the rig knows: sample rate, acquisition filter,
  clamped tail, the shaker's largest base acceleration.

Checked together: the largest PZT voltage must be reachable within the DAC's full scale
(``max_pzt_voltage_v / pzt_amplifier_gain <= dac_full_scale_v``) -- otherwise the limit the
controllers are bounded by would be one the hardware cannot give.

The shipped ``config/calibration.yaml`` is the dissertation's rig (V_exc = 10 V, G_amp = 1000, GF = 2.12:
188.7 ue per conditioner volt) with a 100 mV/g accelerometer and 20 V/V amplifiers (the dissertation does
not report the last two: typical values, named here); a lab replaces it with its own.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

from tail_common.acquisition import (STANDARD_GRAVITY_M_S2, BridgeConfig, LowPassConfig, bridge_voltage_to_strain,
                                     check_sample_rate_hz, sample_period_ns, strain_to_bridge_voltage)
from tail_common.config import from_mapping, load_document, param, to_mapping, validate
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS
from tail_common.resources import package_config_path
from tail_common.rig_description import RigDescription

__all__ = ["RigCalibration", "load_calibration", "default_calibration_path"]


@dataclasses.dataclass(frozen=True)
class RigCalibration:
    """What the bridge needs to know of the rig behind the target (module docstring)."""

    sample_rate_hz: float = param(2000.0, description="the target's hardware sample clock", unit="Hz", gt=0.0)
    acquisition_filter: LowPassConfig = param(default_factory=LowPassConfig,
                                              description="the anti-aliasing filter before the target's ADCs")
    clamped_tail: str = param("none", description="tail held fixed on the rig (none, right, left)",
                              choices=("none",) + TAILS)
    strain_gage: BridgeConfig = param(default_factory=BridgeConfig, description="strain-gage channels (eq 7.40)")
    accelerometer_v_per_g: float = param(0.1, description="base accelerometer sensitivity", unit="V/g", gt=0.0)
    force_ue_per_s2_per_v: float = param(1.0e4, description="excitation-force monitor scale", unit="ue/s^2/V",
                                         gt=0.0)
    pzt_amplifier_gain: float = param(20.0, description="PZT amplifier gain (PZT volts per DAC volt)", unit="V/V",
                                      gt=0.0)
    dac_full_scale_v: float = param(10.0, description="the target's DAC output range, +/-", unit="V", gt=0.0)
    max_pzt_voltage_v: float = param(200.0, description="hardware limit of the PZT drive, +/-", unit="V", gt=0.0)
    max_pzt_slew_v_per_s: float = param(1.0e5, description="hardware slew limit of the PZT drive", unit="V/s",
                                        gt=0.0)
    max_base_accel_g: float = param(10.0, description="the shaker's largest base acceleration", unit="g", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)
        check_sample_rate_hz(self.sample_rate_hz)
        reach = self.dac_full_scale_v * self.pzt_amplifier_gain
        if not self.max_pzt_voltage_v <= reach:
            raise ConfigError(
                f"max_pzt_voltage_v = {self.max_pzt_voltage_v:g} V is beyond what the DAC can ask of the amplifier "
                f"(dac_full_scale_v x pzt_amplifier_gain = {reach:g} V); lower it or fix the gain")

    @property
    def sample_period_ns(self) -> int:
        """The target's sample period, exact, ns."""
        return sample_period_ns(self.sample_rate_hz)

    @property
    def strain_full_scale_ue(self) -> float:
        """Strain at the conditioner's full scale, ue."""
        return bridge_voltage_to_strain(self.strain_gage.full_scale_v, self.strain_gage)

    # -- raw <-> engineering units ------------------------------------------------------
    def strain_ue(self, gage_v: float) -> float:
        """Strain (ue) of a gage conditioner's output (V), eq 7.40."""
        return bridge_voltage_to_strain(gage_v, self.strain_gage)

    def gage_v(self, strain_ue: float) -> float:
        """The conditioner output (V) of a strain (ue): what a target's ADC reads."""
        return strain_to_bridge_voltage(strain_ue, self.strain_gage)

    def base_accel_m_s2(self, accelerometer_v: float) -> float:
        """Base acceleration (m/s^2, as /base/accel carries it) of the accelerometer's output (V)."""
        return accelerometer_v / self.accelerometer_v_per_g * STANDARD_GRAVITY_M_S2

    def force_ue_per_s2(self, monitor_v: float) -> float:
        """Excitation force on a tail (ue/s^2) of its monitor's output (V)."""
        return monitor_v * self.force_ue_per_s2_per_v

    def dac_v(self, pzt_v: float) -> float:
        """The DAC voltage that drives a PZT to ``pzt_v`` (V)."""
        return pzt_v / self.pzt_amplifier_gain

    def pzt_v(self, dac_v: float) -> float:
        """The PZT voltage a DAC voltage drives (V)."""
        return dac_v * self.pzt_amplifier_gain

    def description(self, session_id: str, started_unix_ns: int = 0) -> RigDescription:
        """The rig description the bridge publishes (and every bag of its runs records) for this calibration."""
        return RigDescription(
            session_id=session_id, source="rig_bridge", sample_rate_hz=self.sample_rate_hz,
            acquisition_filter=self.acquisition_filter, strain_full_scale_ue=self.strain_full_scale_ue,
            clamped_tail=self.clamped_tail, max_base_accel_g=self.max_base_accel_g,
            max_pzt_voltage_v=self.max_pzt_voltage_v, max_pzt_slew_v_per_s=self.max_pzt_slew_v_per_s,
            session_started_unix_ns=started_unix_ns, calibration=self.to_json())

    def to_json(self) -> str:
        """The calibration as compact JSON (what the rig description shows)."""
        return json.dumps(to_mapping(self), sort_keys=True, separators=(",", ":"))


def default_calibration_path() -> pathlib.Path:
    """The shipped calibration file (``config/calibration.yaml``)."""
    return package_config_path("tail_rig_bridge", __file__, "calibration.yaml")


def load_calibration(path: str | pathlib.Path | None = None) -> RigCalibration:
    """Read a calibration file (every field present) or the shipped one; one-line ConfigError naming the file."""
    path = default_calibration_path() if path is None else pathlib.Path(path)
    try:
        return from_mapping(RigCalibration, load_document(path))
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}" if str(path) not in str(err) else str(err)) from None
