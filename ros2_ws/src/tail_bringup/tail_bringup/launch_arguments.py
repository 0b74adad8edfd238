"""What the launch files build, ROS-free: their arguments, the graph they start and the rule that ends them.

The launch files (``launch/*.launch.py``) are thin: they declare one
``DeclareLaunchArgument`` per field of :class:`RigLaunchArguments` or
:class:`IdentificationLaunchArguments` (default and description from the
field), read the values back into the dataclass (checked once, one line for a
bad value), and start one ``launch_ros.actions.Node`` per :func:`launch_nodes`
entry. Everything they decide is here, where it is tested without ros2launch
(not installable from PyPI).

Choices: every argument has a default that runs as it is -- the main job's
experiment (3 g at 18 Hz, the right tail plucked by 5 ue) for 10 s of rig time
with open-loop (zero-law) controllers, so ``ros2 launch tail_bringup
rig.launch.py`` does something and ends; ``duration_s:=0`` runs until Ctrl-C.
A launch ends when the plant process exits (:data:`END_OF_RUN_PROCESS`; with
``rig:=emulator|udp`` the bridge's, :func:`end_of_run_process`, which ends the run at
``duration_s`` of its target's samples the same way, ramping the outputs to 0 V): the
plant runs with ``shutdown_when_done`` whenever the run has an end, and the
launch file's ``OnProcessExit`` handler on it emits ``Shutdown``, which stops
the controllers, the generator and the recorder (the recorder closes its bag
cleanly on that SIGINT).
"""

from __future__ import annotations

import dataclasses
import pathlib
import tempfile
import time
from typing import Any, Mapping

from tail_common.config import from_mapping, param, validate
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS
from tail_excitation.generator_settings import GeneratorSettings, program_from_settings
from tail_excitation.programs import write_program
from tail_identification.plan import PlanSettings, identification_plan

from .graph import END_OF_RUN, NodeSpec, node_specs
from .graph_spec import ControllerSpec, GraphSpec, PlantSpec

__all__ = ["RigLaunchArguments", "IdentificationLaunchArguments", "END_OF_RUN_PROCESS", "end_of_run_process",
           "declared_arguments",
           "arguments_from_strings", "launch_nodes", "identification_launch_nodes", "launch_security",
           "launch_node_options"]

#: The process whose exit ends a launch.
END_OF_RUN_PROCESS = "plant_simulator"
LAWS = ("none", "zero", "linear_velocity", "cubic_velocity", "ppf", "saturation", "neural")


@dataclasses.dataclass(frozen=True)
class RigLaunchArguments:
    """Arguments of ``rig.launch.py`` and ``record.launch.py`` (``ros2 launch ... --show-args`` lists them)."""

    program_file: str = param("", description="excitation program YAML; empty = the inline sine below")
    output: str = param("shaker", description="inline program: shaker (parametric) or exciter (direct)",
                        choices=("shaker", "exciter"))
    amplitude_g: float = param(3.0, description="inline program: sine amplitude (g)", unit="g", ge=0.0, le=10.0)
    frequency_hz: float = param(18.0, description="inline program: sine frequency (Hz)", unit="Hz", gt=0.0,
                                le=200.0)
    pluck_tail: str = param("right", description="inline program: tail plucked at 0.5 s, or none",
                            choices=("none",) + TAILS)
    pluck_strain_ue: float = param(5.0, description="inline program: pluck release strain (ue)", unit="ue",
                                   ge=-300.0, le=300.0)
    duration_s: float = param(10.0, description="rig time to run (s); the launch ends with the run; 0 = until "
                              "Ctrl-C", unit="s", ge=0.0, le=86400.0)
    mode: str = param("lockstep", description="lockstep (deterministic) or realtime (wall clock)",
                      choices=("lockstep", "realtime"))
    seed: int = param(0, description="seed of the measurement noise (rig.seed)", ge=0, le=2**31 - 1)
    model_file: str = param("", description="plant parameter file (plant and controllers); empty = the shipped one")
    rig_file: str = param("", description="simulated rig file; empty = the shipped rig.yaml")
    right_law: str = param("zero", description="right tail's control law; none = no controller", choices=LAWS)
    left_law: str = param("zero", description="left tail's control law; none = no controller", choices=LAWS)
    record: bool = param(False, description="also record every rig topic into a bag")
    bag: str = param("", description="bag to record into (must not exist); empty = bags/rig_<UTC time>")
    identification: bool = param(False, description="also start the identification node (live runs)")
    keystore: str = param("", description="DDS-Security keystore (tail_keystore create DIR): each node runs in its "
                          "enclave, Enforce mode; empty = security off")
    rig: str = param("sim", description="what drives the graph: sim (the plant simulator), emulator (the rig bridge "
                     "and the emulated target, real time) or udp (the bridge to a target at target_host:target_port)",
                     choices=("sim", "emulator", "udp"))
    target_host: str = param("127.0.0.1", description="rig:=udp: the real-time target's address")
    target_port: int = param(25000, description="rig:=udp: the target's UDP port (rig:=emulator: a free one)", ge=1,
                             le=65535)
    calibration_file: str = param("", description="rig:=emulator|udp: the rig's calibration file; empty = the "
                                  "shipped one")

    def __post_init__(self) -> None:
        validate(self)
        if self.right_law == "none" and self.left_law == "none" and self.mode == "lockstep":
            raise ConfigError("right_law and left_law are both none: a lockstep plant would run free and outpace "
                              "every subscriber; give one tail a law (zero is open loop) or use mode:=realtime")


@dataclasses.dataclass(frozen=True)
class IdentificationLaunchArguments:
    """Arguments of ``identification.launch.py``: one experiment of the identification plan, recorded."""

    experiment: str = param("clamped_right", description="the plan's experiment to run and record",
                            choices=("clamped_right", "clamped_left", "coupled"))
    seed: int = param(0, description="seed of the measurement noise", ge=0, le=2**31 - 1)
    model_file: str = param("", description="prior plant parameters the plan is designed from (and the "
                            "simulated plant); empty = the shipped ones")
    bag: str = param("", description="bag to record into (must not exist); empty = "
                     "bags/identification_<experiment>_<UTC time>")
    keystore: str = param("", description="DDS-Security keystore (tail_keystore create DIR): each node runs in its "
                          "enclave, Enforce mode; empty = security off")

    def __post_init__(self) -> None:
        validate(self)


def declared_arguments(kind: type) -> list[tuple[str, str, str]]:
    """``(name, default text, description)`` of every argument, as the launch file declares them."""
    out = []
    for f in dataclasses.fields(kind):
        default = f.default
        text = ("true" if default else "false") if isinstance(default, bool) else str(default)
        out.append((f.name, text, f.metadata["description"]))
    return out


def _parse(kind: type, name: str, text: str) -> Any:
    annotation = {f.name: f.type for f in dataclasses.fields(kind)}[name]
    try:
        if annotation in ("bool", bool):
            if text.lower() not in ("true", "false"):
                raise ValueError
            return text.lower() == "true"
        if annotation in ("int", int):
            return int(text)
        if annotation in ("float", float):
            return float(text)
    except ValueError:
        raise ConfigError(f"launch argument {name}:={text!r} must be a {annotation}") from None
    return text


def arguments_from_strings(kind: type, values: Mapping[str, str]):
    """The arguments a launch was given (strings, as ``LaunchConfiguration`` holds them), checked."""
    names = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(f"unknown launch argument {unknown[0]}; accepted: {', '.join(sorted(names))}")
    return from_mapping(kind, {k: _parse(kind, k, v) for k, v in values.items()}, where="launch",
                        require_all=False)


def _default_bag(stem: str) -> str:
    return f"bags/{stem}_{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"


def _recorder(bag: str) -> NodeSpec:
    return NodeSpec("bag_recorder", "tail_bags", "bag_recorder", None, {"output": bag}, False)


def rig_graph(args: RigLaunchArguments) -> GraphSpec:
    """The graph ``rig.launch.py`` starts."""
    plant: dict[str, Any] = {"duration_s": args.duration_s, "shutdown_when_done": args.duration_s > 0.0,
                             "mode": args.mode, "rig.seed": args.seed}
    if args.model_file:
        plant["model_file"] = args.model_file
    if args.rig_file:
        plant["rig_file"] = args.rig_file
    if args.program_file:
        generator = GeneratorSettings(program_file=args.program_file)
    else:
        generator = GeneratorSettings(output=args.output, amplitude_g=args.amplitude_g, frequency_hz=args.frequency_hz,
                                      duration_s=args.duration_s, pluck_tail=args.pluck_tail,
                                      pluck_strain_ue=args.pluck_strain_ue)
    program_from_settings(generator)  # (the program is checked here, before any process starts)
    laws = {"right": args.right_law, "left": args.left_law}
    recorded = {"min_command_subscribers": 2} if args.record else {}  # (the plant and the recorder: every command)
    controllers = {t: None if laws[t] == "none" else
                   ControllerSpec({"law": laws[t], **recorded,
                                   **({"model_file": args.model_file} if args.model_file else {})})
                   for t in TAILS}
    present = [t for t in TAILS if controllers[t] is not None]
    plant["wait_for_controllers"] = "both" if len(present) == 2 else present[0] if present else "none"
    if args.record:
        plant["min_strain_subscribers"] = 1 + int(len(present) == 2)  # the recorder (and a controller) first
    bridge: dict[str, Any] = {}
    if args.rig == "udp":
        bridge.update(target_host=args.target_host, target_port=args.target_port)
    if args.rig != "sim" and args.calibration_file:
        bridge["calibration_file"] = args.calibration_file
    return GraphSpec(PlantSpec.from_parameters(plant), generator, controllers, rig=args.rig,
                     bridge=bridge).with_session()


def end_of_run_process(args) -> str:
    """The process whose exit ends a launch: the plant simulator, or with ``rig:=emulator|udp`` the rig bridge."""
    return END_OF_RUN[getattr(args, "rig", "sim")]


def launch_nodes(args: RigLaunchArguments) -> list[NodeSpec]:
    """The processes of ``rig.launch.py`` (``record.launch.py``: with ``record``), in start order."""
    specs = node_specs(rig_graph(args))
    extra = []
    if args.record:
        extra.append(_recorder(args.bag or _default_bag("rig")))
    if args.identification:
        extra.append(NodeSpec("identification", "tail_identification", "identification_node", None, {}, True))
    return extra + specs  # (the plant, the clock, last)


def identification_launch_nodes(args: IdentificationLaunchArguments,
                                program_dir: str | pathlib.Path | None = None) -> list[NodeSpec]:
    """The processes of ``identification.launch.py``: one plan experiment with zero-law controllers, recorded.

    The experiment's program is written to ``program_dir`` (a new temporary folder by default) for the
    generator to read.
    """
    from tail_common.parameters import load_plant_parameters

    prior = load_plant_parameters(args.model_file or None)
    experiment = next(e for e in identification_plan(prior, PlanSettings(seed=args.seed)) if e.name == args.experiment)
    folder = pathlib.Path(program_dir) if program_dir else pathlib.Path(tempfile.mkdtemp(prefix="tail_identification_"))
    program_file = folder / f"{experiment.name}_program.yaml"
    write_program(program_file, experiment.program)
    plant = {**experiment.rig, "duration_s": experiment.duration_s, "shutdown_when_done": True,
             "min_strain_subscribers": 2}
    if args.model_file:
        plant["model_file"] = args.model_file
    graph = GraphSpec(PlantSpec.from_parameters(plant), GeneratorSettings(program_file=str(program_file)),
                      {t: ControllerSpec({"law": "zero"}) for t in TAILS}).with_session()
    return [_recorder(args.bag or _default_bag(f"identification_{experiment.name}"))] + node_specs(graph)


def launch_security(args, nodes: list[NodeSpec]):
    """The launch's :class:`~tail_security.bringup.Security` (None without ``keystore``), checked for ``nodes``.

    Checked before any process starts: the keystore, every node's enclave and the middleware's plugins, each
    failure one line.
    """
    if not args.keystore:
        return None
    from tail_security.bringup import Security

    security = Security(pathlib.Path(args.keystore))
    security.check([node.enclave for node in nodes if not node.plain])
    return security


def launch_node_options(spec: NodeSpec, security=None) -> dict[str, Any]:
    """The keyword arguments of the ``launch_ros`` ``Node`` that starts ``spec`` (in its enclave with ``security``).

    A plain process (the emulated target): the ``cmd`` and ``name`` of a ``launch.actions.ExecuteProcess``.
    With security: ``ros_arguments`` ``--enclave <the node's enclave>`` and ``additional_env`` the
    ``ROS_SECURITY_*`` variables (:meth:`tail_security.bringup.Security.environment`); what a
    :class:`~tail_bringup.graph.ProcessGraph` passes each process too.
    """
    if spec.plain:
        from .graph import executable_path

        return {"cmd": [executable_path(spec.package, spec.executable), *spec.arguments], "name": spec.name}
    options: dict[str, Any] = {"package": spec.package, "executable": spec.executable, "namespace": spec.namespace,
                               "parameters": [{**spec.parameters, "use_sim_time": spec.use_sim_time}]}
    if security is not None:
        options.update(ros_arguments=security.ros_arguments(spec.enclave), additional_env=security.environment({}))
    return options
