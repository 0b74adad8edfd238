"""An experiment's rig facts, for the rig bridge and its emulated target: one owner, two consumers.

A lockstep experiment states its rig in the plant's ``rig.*`` parameters
(:class:`tail_model.rig.RigConfig`: sample rate, integrator substeps, clamped tail, noise seed, initial
state, sensor noise, limits). Through the bridge the same facts have two consumers that must agree:

* the **calibration** (:class:`tail_rig_bridge.calibration.RigCalibration`), read by the bridge (its rig
  description, what every bag records: rate, acquisition filter, clamped tail, full scale, limits) and by
  the emulated target (its sample clock, clamped tail, limits);
* the **emulated target's options** (:class:`tail_rig_bridge.emulated_target.TargetConfig`): what only an
  emulated plant has -- integrator substeps, noise seed and levels, initial state.

:func:`through_emulator` derives both from the plant's :class:`~tail_model.rig.RigConfig` (the one
owner), writes the calibration file both processes read, and returns the graph with ``rig =
"emulator"``. The emulated target rebuilds its rig as
:func:`tail_rig_bridge.emulated_target.rig_config_of` (calibration, options); :func:`check_round_trip`
asserts that this gives back the experiment's ``RigConfig`` field for field, so that a fact added to one
side and forgotten on the other is refused at once (one line) instead of silently running another rig.

What the calibration holds beyond the rig facts (gage bridge constants of eq 7.40, accelerometer and
force-monitor scales, amplifier gain, DAC range) comes from the base calibration file (default: the
shipped one): the conversion raw volts <-> units is the rig's, not the experiment's.
"""

from __future__ import annotations

import dataclasses
import pathlib

from tail_common.config import to_mapping
from tail_common.errors import ConfigError
from tail_model.rig import RigConfig, load_rig_config
from tail_rig_bridge.calibration import RigCalibration, load_calibration
from tail_rig_bridge.emulated_target import TargetConfig, rig_config_of

from .graph_spec import GraphSpec

__all__ = ["emulated_rig", "check_round_trip", "write_calibration", "through_emulator", "CALIBRATION_FILE"]

#: File name of the derived calibration in the run's folder.
CALIBRATION_FILE = "calibration.yaml"


def emulated_rig(rig: RigConfig, base: RigCalibration | None = None) -> tuple[RigCalibration, dict]:
    """The calibration and the emulated target's options (``TargetConfig`` fields) of ``rig``."""
    base = base or load_calibration()
    calibration = dataclasses.replace(
        base, sample_rate_hz=rig.sample_rate_hz, acquisition_filter=rig.acquisition_filter,
        clamped_tail=rig.clamped_tail, strain_gage=rig.strain_gage, max_base_accel_g=rig.max_base_accel_g,
        max_pzt_voltage_v=rig.max_pzt_voltage_v, max_pzt_slew_v_per_s=rig.max_pzt_slew_v_per_s)
    options = {"seed": rig.seed, "integrator_substeps": rig.integrator_substeps,
               "strain_noise_rms_v": rig.strain_gage.noise_rms_v,
               "accelerometer_noise_rms_g": rig.accelerometer_noise_rms_g,
               "initial_strain_ue": tuple(rig.initial_strain_ue),
               "initial_velocity_ue_per_s": tuple(rig.initial_velocity_ue_per_s)}
    check_round_trip(rig, calibration, options)
    return calibration, options


def check_round_trip(rig: RigConfig, calibration: RigCalibration, options: dict) -> None:
    """ConfigError unless the emulated target rebuilds exactly ``rig`` from ``calibration`` and ``options``."""
    rebuilt = rig_config_of(calibration, TargetConfig(**options))
    differ = [f.name for f in dataclasses.fields(RigConfig) if getattr(rebuilt, f.name) != getattr(rig, f.name)]
    if differ:
        raise ConfigError(f"the emulated target would not run the experiment's rig: {', '.join(differ)} differ "
                          "(tail_bringup.emulated_rig and tail_rig_bridge.emulated_target.rig_config_of disagree)")


def write_calibration(path: pathlib.Path, calibration: RigCalibration) -> pathlib.Path:
    """Write ``calibration`` as a parameter file the bridge and the target load; checked by loading it back."""
    import yaml

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("# derived from the experiment's rig (tail_bringup.emulated_rig)\n"
                    + yaml.safe_dump({"/**": {"ros__parameters": to_mapping(calibration)}}))
    if load_calibration(path) != calibration:
        raise ConfigError(f"{path}: the written calibration does not read back as written")
    return path


def through_emulator(graph: GraphSpec, folder: pathlib.Path, base_calibration: str | None = None) -> GraphSpec:
    """``graph`` run through the bridge and the emulated target, with the plant's rig facts (module docstring).

    Writes ``folder/calibration.yaml``. Emulated-network options already in ``graph.target`` are kept;
    a target option that is a rig fact (seed, substeps, noise, initial state) is refused: it belongs in
    the plant's ``rig.*``.
    """
    rig = graph.plant.rig or load_rig_config(graph.plant.rig_file or None)
    calibration, options = emulated_rig(rig, load_calibration(base_calibration))
    clash = sorted(set(options) & set(graph.target))
    if clash:
        raise ConfigError(f"emulated target option {clash[0]} is a rig fact: give it in the plant's rig.* parameters")
    path = write_calibration(pathlib.Path(folder) / CALIBRATION_FILE, calibration)
    return dataclasses.replace(graph, rig="emulator", bridge={**graph.bridge, "calibration_file": str(path)},
                               target={**graph.target, **options})
