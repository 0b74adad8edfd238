"""The rig's node graph as one typed, validated description: what every bring-up builds its nodes from.

A :class:`GraphSpec` holds a :class:`PlantSpec` (the plant simulator: how it
drives the rig, the model and the rig it simulates), the excitation
generator's :class:`~tail_excitation.generator_settings.GeneratorSettings`
(or None: no generator) and a :class:`ControllerSpec` per tail (None: no
controller on that tail). Each is checked when it is built -- an unknown
parameter name is refused with the closest known one, a bad value with its
range -- so a bad experiment file or command line fails before anything
starts, and the in-process graph, the process graph and the launch file all
start the same nodes with the same parameters (:meth:`GraphSpec.parameters`).

Node parameters cross process boundaries as ROS parameters (``-p name:=value``,
a parameter file, a launch file's dictionary): :meth:`PlantSpec.parameters`
and :meth:`ControllerSpec.parameters` give them, flat and dotted, as a node
declares them.
"""

from __future__ import annotations

import dataclasses
import difflib
from typing import Any, Mapping

from tail_common.actuator_limits import check_within_limits
from tail_common.config import flatten, from_mapping, to_mapping, unflatten
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters, load_plant_parameters
from tail_controllers.settings import default_settings, default_setup, setup_with_parameters, with_parameters
from tail_excitation.generator_settings import GeneratorSettings, program_from_settings
from tail_model.rig import RigConfig, load_rig_config
from tail_plant_sim.settings import PlantNodeSettings

__all__ = ["PlantSpec", "ControllerSpec", "GraphSpec", "closest_name_hint", "RIGS", "BRIDGE_FILE_KEYS"]

#: What drives the graph: the plant simulator (``sim``), the rig bridge with the emulated target as a
#: process beside it (``emulator``), or the bridge alone, to a target at its ``target_host:target_port``
#: (``udp``: a lab's hardware).
RIGS = ("sim", "emulator", "udp")
#: Bridge-node parameters that are not :class:`~tail_rig_bridge.bridge_core.BridgeSettings` fields.
BRIDGE_FILE_KEYS = ("calibration_file", "clock_period_samples")

#: Plant parameters that are not settings, model or rig fields.
PLANT_FILE_KEYS = ("model_file", "rig_file", "session_id")


def closest_name_hint(name: str, known) -> str:
    """``"; did you mean X?"`` for the known name closest to ``name`` (empty when none is close)."""
    match = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f"; did you mean {match[0]}?" if match else ""


@dataclasses.dataclass(frozen=True)
class PlantSpec:
    """The plant simulator node: how it drives the rig, and (when given) the model and rig it simulates.

    ``model`` and ``rig`` None: the node's files (``model_file``, ``rig_file``,
    empty = the shipped ones) say.
    """

    settings: PlantNodeSettings = dataclasses.field(default_factory=PlantNodeSettings)
    model: PlantParameters | None = None
    rig: RigConfig | None = None
    model_file: str = ""
    rig_file: str = ""
    session_id: str = ""

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any], where: str = "plant") -> "PlantSpec":
        """From plant-node parameters (``model.*``, ``rig.*``, settings, the file names), each checked."""
        flat = flatten(parameters)
        files = {k: flat.get(k, "") for k in PLANT_FILE_KEYS}
        for key, value in files.items():
            if not isinstance(value, str):
                raise ConfigError(f"{where}.{key} = {value!r} must be text")
        model = flatten(to_mapping(load_plant_parameters(files["model_file"] or None)))
        rig = flatten(to_mapping(load_rig_config(files["rig_file"] or None)))
        settings = flatten(to_mapping(PlantNodeSettings()))
        known = set(PLANT_FILE_KEYS) | {f"model.{k}" for k in model} | {f"rig.{k}" for k in rig} | set(settings)
        for name in sorted(flat):
            if name not in known:
                raise ConfigError(f"unknown plant parameter {where}.{name}{closest_name_hint(name, known)} "
                                  "(accepted: model.*, rig.*, mode, duration_s, command_timeout_s, ...)")
        parts = {}
        for prefix, kind, base in (("model.", PlantParameters, model), ("rig.", RigConfig, rig)):
            changed = {k[len(prefix):]: v for k, v in flat.items() if k.startswith(prefix)}
            parts[prefix[:-1]] = (from_mapping(kind, unflatten({**base, **changed}), where=f"{where}.{prefix[:-1]}")
                                  if changed else None)
        node_settings = from_mapping(PlantNodeSettings, {k: v for k, v in flat.items() if k in settings},
                                     where=where, require_all=False)
        return cls(node_settings, parts["model"], parts["rig"], **files)

    def replace(self, **settings: Any) -> "PlantSpec":
        """A copy with node settings changed (``duration_s=...``), checked."""
        merged = {**to_mapping(self.settings), **settings}
        return dataclasses.replace(self, settings=from_mapping(PlantNodeSettings, merged, where="plant"))

    def parameters(self) -> dict[str, Any]:
        """The node's ROS parameters: the settings, and the model and rig in full when given."""
        out: dict[str, Any] = {k: v for k, v in zip(PLANT_FILE_KEYS, (self.model_file, self.rig_file, self.session_id))
                               if v}
        if self.model is not None:
            out.update({f"model.{k}": v for k, v in flatten(to_mapping(self.model)).items()})
        if self.rig is not None:
            out.update({f"rig.{k}": v for k, v in flatten(to_mapping(self.rig)).items()})
        out.update(flatten(to_mapping(self.settings)))
        return out

    @property
    def sample_rate_hz(self) -> float:
        """The rate the simulated rig will run at."""
        return (self.rig or load_rig_config(self.rig_file or None)).sample_rate_hz


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """One tail's controller node: parameter overrides (flat names), checked against the controller's own.

    Names are the controller's read-only setup (``safety.voltage_limit_v``),
    its run-time settings (``law``, ``cubic_velocity.gain_s_per_ue2``) and
    ``model_file`` / ``sample_rate_hz``; values are checked as the node checks
    them at start.
    """

    parameters: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        flat = flatten(dict(self.parameters))
        object.__setattr__(self, "parameters", flat)
        plant = load_plant_parameters(flat.get("model_file") or None)
        setup = flatten(to_mapping(default_setup(TAILS[0], plant)))
        settings = flatten(to_mapping(default_settings(TAILS[0], plant)))
        known = set(setup) | set(settings) | {"model_file", "sample_rate_hz", "tail"}
        for name in sorted(flat):
            if name not in known:
                raise ConfigError(f"unknown controller parameter {name}{closest_name_hint(name, known)}")
        setup_with_parameters(default_setup(TAILS[0], plant), {k: v for k, v in flat.items() if k in setup})
        with_parameters(default_settings(TAILS[0], plant), {k: v for k, v in flat.items() if k in settings})
        rate = flat.get("sample_rate_hz", 0.0)
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or rate < 0:
            raise ConfigError(f"controller sample_rate_hz = {rate!r} must be a rate >= 0 (0 = the rig's)")

    @property
    def law(self) -> str:
        """The law the controller starts with."""
        return str(self.parameters.get("law", "zero"))

    def setup(self, tail: str):
        """The controller's read-only setup for ``tail`` (its safety limits, ...), as the node will build it."""
        plant = load_plant_parameters(self.parameters.get("model_file") or None)
        base = default_setup(tail, plant)
        known = flatten(to_mapping(base))
        return setup_with_parameters(base, {k: v for k, v in self.parameters.items() if k in known})

    def settings(self, tail: str):
        """The controller's starting run-time settings for ``tail``."""
        plant = load_plant_parameters(self.parameters.get("model_file") or None)
        base = default_settings(tail, plant)
        known = flatten(to_mapping(base))
        return with_parameters(base, {k: v for k, v in self.parameters.items() if k in known})


@dataclasses.dataclass(frozen=True)
class GraphSpec:
    """The rig's graph: a plant, a generator (or None) and a controller per tail (or None)."""

    plant: PlantSpec = dataclasses.field(default_factory=PlantSpec)
    generator: GeneratorSettings | None = None
    controllers: Mapping[str, ControllerSpec | None] = dataclasses.field(
        default_factory=lambda: {t: ControllerSpec() for t in TAILS})
    #: The generator's program when its file is not written yet (checked instead of reading the file).
    program: Any = dataclasses.field(default=None, compare=False, repr=False)
    #: What drives the graph (:data:`RIGS`); with ``emulator`` or ``udp`` the plant's ``duration_s``,
    #: ``shutdown_when_done`` and ``wait_for_controllers`` go to the bridge, its model and rig are the
    #: emulated target's (model file, ``rig.seed``), and the rest of the plant's settings are unused.
    rig: str = "sim"
    #: Parameters of the bridge node (``target_host``, ``target_port``, ``calibration_file``, ... :
    #: :class:`~tail_rig_bridge.bridge_core.BridgeSettings` and :data:`BRIDGE_FILE_KEYS`), checked.
    bridge: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    #: Command-line options of the emulated target (``rig="emulator"``), e.g. ``{"net_loss": 0.01}``:
    #: :class:`~tail_rig_bridge.emulated_target.TargetConfig` fields and ``net_`` + network fields.
    target: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.rig not in RIGS:
            raise ConfigError(f"rig = {self.rig!r} is not one of {', '.join(RIGS)}")
        self._check_bridge()
        unknown = sorted(set(self.controllers) - set(TAILS))
        if unknown:
            raise ConfigError(f"controllers: unknown tail {unknown[0]!r}; accepted: {', '.join(TAILS)}")
        object.__setattr__(self, "controllers", {t: self.controllers.get(t) for t in TAILS})
        self._check_against_the_rig()

    def _check_bridge(self) -> None:
        """The bridge's parameters and the emulated target's options, checked as the processes will."""
        from tail_rig_bridge.bridge_core import BridgeSettings
        from tail_rig_bridge.emulated_target import NetworkConfig, TargetConfig

        object.__setattr__(self, "bridge", dict(self.bridge))
        object.__setattr__(self, "target", dict(self.target))
        known = {f.name for f in dataclasses.fields(BridgeSettings)} | set(BRIDGE_FILE_KEYS)
        for name in sorted(self.bridge):
            if name not in known:
                raise ConfigError(f"unknown bridge parameter {name}{closest_name_hint(name, known)}")
        from_mapping(BridgeSettings, {k: v for k, v in self.bridge.items() if k not in BRIDGE_FILE_KEYS},
                     where="bridge", require_all=False)
        network = {f"net_{f.name}" for f in dataclasses.fields(NetworkConfig)}
        known = {f.name for f in dataclasses.fields(TargetConfig) if f.name != "network"} | network
        for name in sorted(self.target):
            if name not in known:
                raise ConfigError(f"unknown emulated target option {name}{closest_name_hint(name, known)}")
        if self.target and self.rig != "emulator":
            raise ConfigError(f"emulated target options are given but rig = {self.rig!r}; use rig = emulator")
        TargetConfig(network=NetworkConfig(**{k[4:]: v for k, v in self.target.items() if k in network}),
                     **{k: v for k, v in self.target.items() if k not in network})

    def _check_against_the_rig(self) -> None:
        """What the nodes would refuse once running, refused now: limits beyond the rig's hardware, another rate.

        Every controller's safety limits must lie within the rig's PZT limits
        and its ``sample_rate_hz`` (when given) must be the rig's; the program's
        sine amplitudes on the shaker within the shaker's limit (random steps
        are clipped and counted by the plant at run time).
        """
        rig = self.plant.rig or load_rig_config(self.plant.rig_file or None)
        for tail, spec in self.controllers.items():
            if spec is None:
                continue
            safety = spec.setup(tail).safety
            check_within_limits(safety.voltage_limit_v, safety.slew_limit_v_per_s, rig.max_pzt_voltage_v,
                                rig.max_pzt_slew_v_per_s, f"the {tail} controller")
            rate = spec.parameters.get("sample_rate_hz", 0.0)
            if rate and rate != rig.sample_rate_hz:
                raise ConfigError(f"the {tail} controller is set to sample_rate_hz = {rate:g} but the rig samples at "
                                  f"{rig.sample_rate_hz:g} Hz; give the rig's rate or 0 (take the rig's)")
        if self.generator is not None:
            program = self.program if self.program is not None else program_from_settings(self.generator)
            peak = program.peak_amplitude_g()
            if program.output == "shaker" and peak > rig.max_base_accel_g:
                raise ConfigError(f"the excitation program asks for {peak:g} g of base acceleration; the rig's shaker "
                                  f"gives at most {rig.max_base_accel_g:g} g (rig.max_base_accel_g)")

    @classmethod
    def from_parameters(cls, plant: Mapping[str, Any] | None = None, generator: Mapping[str, Any] | None = None,
                        controllers: Mapping[str, Mapping[str, Any] | None] | None = None) -> "GraphSpec":
        """From node parameters (as ``ros2 run -p`` or a launch file gives them), each part checked."""
        gen = (from_mapping(GeneratorSettings, dict(generator), where="generator", require_all=False)
               if generator is not None else None)
        if controllers is None:
            controllers = {t: {} for t in TAILS}
        return cls(PlantSpec.from_parameters(plant or {}), gen,
                   {t: (ControllerSpec(c) if c is not None else None) for t, c in controllers.items()})

    @property
    def present_tails(self) -> tuple[str, ...]:
        """Tails with a controller."""
        return tuple(t for t in TAILS if self.controllers[t] is not None)

    def with_session(self) -> "GraphSpec":
        """A copy whose plant names its session (a new random id if it names none), for every node to take.

        With ``rig = "emulator"`` and no ``target_port`` for the bridge, also a free UDP port for the target.
        """
        spec = self
        if not spec.plant.session_id:
            from tail_model.rig import new_session_id

            spec = dataclasses.replace(spec, plant=dataclasses.replace(spec.plant, session_id=new_session_id()))
        if spec.rig == "emulator" and "target_port" not in spec.bridge:
            spec = dataclasses.replace(spec, bridge={**spec.bridge, "target_port": _free_udp_port()})
        return spec

    def with_plant(self, **settings: Any) -> "GraphSpec":
        """A copy with plant-node settings changed (``duration_s=...``)."""
        return dataclasses.replace(self, plant=self.plant.replace(**settings))

    def generator_parameters(self) -> dict[str, Any] | None:
        """The generator node's ROS parameters (the fields that differ from its defaults)."""
        if self.generator is None:
            return None
        defaults = to_mapping(GeneratorSettings())
        return {k: v for k, v in to_mapping(self.generator).items() if v != defaults[k]}


def _free_udp_port() -> int:
    """A UDP port on 127.0.0.1 free now (the emulated target of one run listens on it)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]
