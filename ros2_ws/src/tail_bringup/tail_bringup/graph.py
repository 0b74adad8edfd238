"""Bring up the rig's node graph: all nodes in one process, or each in its own process.

``ros2 launch tail_identification rig.launch.py`` does the multi-process
bring-up on a full ROS 2 install; ros2launch is not installable here, so
:class:`ProcessGraph` starts the same installed executables with the same
arguments itself, and :class:`InProcessGraph` composes the nodes in one
executor (the default bring-up, and what the tests use; docs/node_graph.md).

Both take the same description, a :class:`~tail_bringup.graph_spec.GraphSpec`
(the plant, the excitation generator or none, each tail's controller or
none), and start the same nodes with the same parameters (:func:`node_specs`).

With DDS-Security (``security``, a :class:`tail_security.bringup.Security`)
:class:`ProcessGraph` checks the keystore, every enclave it needs and the
middleware's plugins first (one line, nothing started), then runs each node in
its enclave (``--ros-args --enclave``, :attr:`NodeSpec.enclave`) with the
``ROS_SECURITY_*`` environment. The in-process graph has no such option: its
nodes share one DDS participant, which has one identity -- a process that
holds several enclaves' keys is all of them -- so a secured rig runs every
node in its own process.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import subprocess
import time
from typing import Any, Callable, Mapping

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.task import Future

from tail_common.access_policy import ENCLAVE_ROOT, enclave_of_node
from tail_common.errors import ConfigError
from tail_common.process_lifetime import child_environment
from tail_common.ros.collector import SampleCollector
from tail_common.ros.node_main import freeze_startup_objects, make_executor
from tail_common.ros.transport import apply_rig_transport
from tail_common.topics import tail_namespace
from tail_controllers.controller_node import TailControllerNode
from tail_excitation.generator_node import ExcitationGeneratorNode
from tail_plant_sim.plant_node import PlantSimulatorNode
from tail_rig_bridge.bridge_core import BridgeSettings

from .graph_spec import GraphSpec

__all__ = ["InProcessGraph", "ProcessGraph", "NodeSpec", "node_specs", "ros_args", "executable_path",
           "local_collector", "END_OF_RUN"]


#: Parameters of the plant and controllers that share a process with other nodes (InProcessGraph).
SHARED_PROCESS = {"realtime_priority": 0, "lock_memory": False}
#: ``check_period_s`` of :meth:`InProcessGraph.spin_until` for runs that only wait for their end (wall time): the
#: condition on a timer among the executor's events, not once per event (one round of a Python loop per event
#: cost the in-process lockstep graph a fifth of its speed).
END_CHECK_PERIOD_S = 0.001


def _overrides(params: Mapping[str, Any]) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in params.items()]


def _value_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_value_text(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def ros_args(params: Mapping[str, Any], namespace: str | None = None, use_sim_time: bool = False,
             enclave: str | None = None) -> list[str]:
    """Command-line ``--ros-args`` for an executable with these parameters (in ``enclave`` when given)."""
    args = ["--ros-args"]
    if enclave:
        args += ["--enclave", enclave]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    if use_sim_time:
        args += ["-p", "use_sim_time:=true"]
    for k, v in params.items():
        args += ["-p", f"{k}:={_value_text(v)}"]
    return args


class InProcessGraph:
    """Plant, generator, controllers (and any extra nodes) in one executor, on a private context.

    Parameters
    ----------
    spec : the graph (plant, generator or None, each tail's controller or None)
    extra : factories ``f(context) -> Node`` for more nodes (a collector, a recorder)
    domain_id : DDS domain; None = ROS_DOMAIN_ID of the environment
    """

    def __init__(self, spec: GraphSpec, extra: tuple = (), domain_id: int | None = None):
        if spec.rig != "sim":
            raise ConfigError(f"rig {spec.rig} runs in processes (the bridge is paced by its target's wall clock): "
                              "use ProcessGraph")
        spec = spec.with_session()
        self.spec = spec
        apply_rig_transport()  # (the middleware settings of every rig process; before the participant exists)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.nodes = []
        try:
            # Real-time scheduling and locked memory are a process's; the graph shares this one (a test, a
            # notebook, a job), so its nodes leave both alone.
            params = {s.name: ({**s.parameters, **SHARED_PROCESS} if s.name != "excitation_generator" else s.parameters)
                      for s in node_specs(spec)}
            sim = [Parameter("use_sim_time", value=True)]
            self.plant = PlantSimulatorNode(context=self.context,
                                            parameter_overrides=_overrides(params["plant_simulator"]))
            self.nodes.append(self.plant)
            self.generator = None
            if spec.generator is not None:
                self.generator = ExcitationGeneratorNode(
                    context=self.context, parameter_overrides=sim + _overrides(params["excitation_generator"]))
                self.nodes.append(self.generator)
            self.controllers = {}
            for tail in spec.present_tails:
                node = TailControllerNode(context=self.context, namespace=tail_namespace(tail),
                                          parameter_overrides=sim + _overrides(params[f"{tail}_controller"]))
                self.controllers[tail] = node
                self.nodes.append(node)
            self.extra = [factory(self.context) for factory in extra]
            self.nodes.extend(self.extra)
            self.executor = make_executor(self.context)
            for node in self.nodes:
                self.executor.add_node(node)
            freeze_startup_objects()
        except BaseException:
            self.close()
            raise

    def spin_once(self, timeout_sec: float = 0.05) -> None:
        """Serve one round of callbacks; a configuration error a node met in a callback is raised here."""
        self.executor.spin_once(timeout_sec=timeout_sec)
        self._raise_fatal()

    def _fatal(self) -> Exception | None:
        for node in self.nodes:
            fatal = getattr(node, "fatal_error", None)
            if fatal is not None:
                return fatal
        return None

    def _raise_fatal(self) -> None:
        fatal = self._fatal()
        if fatal is not None:
            raise fatal

    def spin_until(self, condition: Callable[[], bool], timeout_s: float | None = None,
                   stop_when_done: bool = True, check_period_s: float | None = None) -> bool:
        """Spin until ``condition()`` (or, with ``stop_when_done``, the plant is done); False on timeout.

        By default the condition is checked after every event: a caller that acts at a rig time (a fault
        injected at 0.4 s) gets the graph there, however loaded the machine. With ``check_period_s`` the
        events are served inside the executor and the condition is checked on a timer of that (wall)
        period among them -- a fifth faster for a long run (``benchmarks/lockstep_rtf.py``, "all in one
        process"), but the graph may run on past the condition by as long as the timer's event waits,
        which on a loaded machine is unbounded: for runs that only wait for their end.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s

        def reached() -> bool:
            return condition() or (stop_when_done and self.plant.done)

        if check_period_s is None:
            while not reached():
                if deadline is not None and time.monotonic() > deadline:
                    return False
                self.spin_once()
            return condition()
        finished = Future()

        def check() -> None:
            if reached() or self._fatal() is not None or (deadline is not None and time.monotonic() > deadline):
                finished.set_result(None)

        check()
        if not finished.done():
            timer = self.plant.create_timer(check_period_s, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
            try:
                while not finished.done():  # (with no timeout this rclpy's EventsExecutor never returns)
                    self.executor.spin_until_future_complete(finished, timeout_sec=0.1)
            finally:
                self.plant.destroy_timer(timer)
        self._raise_fatal()
        return condition()

    def close(self) -> None:
        """Destroy every node and shut the private context down."""
        executor = getattr(self, "executor", None)
        if executor is not None:
            executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()
        self.nodes = []
        if self.context.ok():
            rclpy.shutdown(context=self.context)

    def __enter__(self) -> "InProcessGraph":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def local_collector(domain_id: int | None = None):
    """A :class:`SampleCollector` in this process, on its own context and executor: ``(collector, executor)``.

    What records a :class:`ProcessGraph`'s run (spin the executor while the processes run); every
    part is destroyed on exit.
    """
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    collector = executor = None
    try:
        collector = SampleCollector(context=context)
        executor = make_executor(context)
        executor.add_node(collector)
        yield collector, executor
    finally:
        if executor is not None:
            executor.shutdown()
        if collector is not None:
            collector.destroy_node()
        rclpy.shutdown(context=context)


def executable_path(package: str, executable: str) -> str:
    """Installed path ``<prefix>/lib/<package>/<executable>`` found through the ament index."""
    from ament_index_python.packages import get_package_prefix

    path = os.path.join(get_package_prefix(package), "lib", package, executable)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"{path} is not an installed executable; build the workspace (scripts/setup.sh)")
    return path


#: Node names that differ from their executable's.
NODE_NAMES = {"identification_node": "identification", "tail_rig_bridge": "rig_bridge", "tail_arm_rig": "rig_arming"}


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One process of the graph: what ``ros2 run`` / a launch file would start."""

    name: str
    package: str
    executable: str
    namespace: str | None
    parameters: dict
    use_sim_time: bool
    #: Command-line arguments of a plain (non-ROS) process (``plain``), e.g. the emulated target's options.
    arguments: tuple = ()
    #: Not a ROS node: started with ``arguments`` only (no ``--ros-args``, no enclave).
    plain: bool = False
    #: A tool's enclave: a tool's node name is in both the monitor's and the operator's enclave
    #: (:data:`tail_common.access_policy.TOOL_NODES`), so the bring-up says which one it runs in.
    tool_enclave: str | None = None

    @property
    def node_name(self) -> str:
        """The fully qualified name of the node the process runs."""
        return f"{self.namespace or ''}/{NODE_NAMES.get(self.executable, self.executable)}"

    @property
    def enclave(self) -> str | None:
        """The DDS-Security enclave the process runs in (:mod:`tail_common.access_policy`); None: not a ROS node."""
        if self.plain:
            return None
        return self.tool_enclave or enclave_of_node(self.node_name)


#: The bridge's own settings among a graph's ``bridge`` parameters (the others: its node's, e.g. the calibration).
_BRIDGE_FIELDS = frozenset(f.name for f in dataclasses.fields(BridgeSettings))


def node_specs(spec: GraphSpec) -> list[NodeSpec]:
    """The graph's processes in start order (controllers and generator first, the plant -- the clock -- last).

    When the plant names its session (:meth:`GraphSpec.with_session`, which both graphs and the launch file
    call), the controllers and the generator are bound to it: they ignore any other rig on the domain.
    """
    session = {"session_id": spec.plant.session_id} if spec.plant.session_id else {}
    plant = spec.plant.settings
    # A real-time plant's controllers run under the same real-time scheduling (unless told otherwise; 10 below
    # the plant's priority measured no better here: ``benchmarks/lockstep_rtf.py --priority-study``). A rig
    # bridge is always real time: its controllers run under the bridge's scheduling (at 1 kHz through the
    # emulated target, 1.0-1.1 % of the samples late against 3.9-24 % under the default scheduler:
    # ``benchmarks/bridge_realtime.py --configs realtime realtime_controllers``, README "Rig bridge").
    if spec.rig != "sim":
        bridge = BridgeSettings(**{k: v for k, v in spec.bridge.items() if k in _BRIDGE_FIELDS})
        realtime = {"realtime_priority": bridge.realtime_priority, "lock_memory": bridge.lock_memory}
    elif plant.mode == "realtime":
        realtime = {"realtime_priority": plant.realtime_priority, "lock_memory": plant.lock_memory}
    else:
        realtime = {}
    specs = [NodeSpec(f"{tail}_controller", "tail_controllers", "tail_controller", tail_namespace(tail),
                      {**realtime, **spec.controllers[tail].parameters, **session}, True)
             for tail in spec.present_tails]
    generator = spec.generator_parameters()
    if generator is not None:
        # The program is held until the plant and every controller are matched to its segments (see
        # tail_excitation.generator_node): discovery across processes can take seconds on a loaded machine.
        generator = {"min_segment_subscribers": 1 + len(specs), **generator, **session}
        specs.append(NodeSpec("excitation_generator", "tail_excitation", "excitation_generator", None,
                              generator, True))
    if spec.rig != "sim":
        return specs + _bridge_specs(spec, session)
    specs.append(NodeSpec("plant_simulator", "tail_plant_sim", "plant_simulator", None, spec.plant.parameters(),
                          False))
    return specs


#: The enclave of the bridge's arming step (an operator's tool: it calls ``/rig/arm``).
OPERATOR_ENCLAVE = f"{ENCLAVE_ROOT}/operator"

#: The process whose exit ends a run that has an end (``shutdown_when_done``), per rig.
END_OF_RUN = {"sim": "plant_simulator", "emulator": "rig_bridge", "udp": "rig_bridge"}


def _bridge_specs(spec: GraphSpec, session: dict) -> list[NodeSpec]:
    """The emulated target (``rig = "emulator"``), the arming step and the bridge, in that order.

    The bridge takes the plant's run settings (``duration_s``, ``shutdown_when_done``, ``wait_for_controllers``,
    and its start-up wait: ``min_strain_subscribers``, ``startup_timeout_s``) and, with a generator, says
    HELLO -- starts the target's run at sample 0 -- only once it holds the program's first segment, so that
    a program event at 0.5 s (the pluck) is not lost to start-up time.
    The arming step (``tail_arm_rig``) arms the bridge as soon as its target is connected and exits: the
    outputs are 0 V until then. With DDS-Security the bridge runs in the plant's enclave (it serves the arm
    and e-stop), the arming step in the operator's (it calls ``/rig/arm``); the emulated target is not a
    ROS node and has none.
    """
    plant = spec.plant.settings
    bridge = {**spec.bridge, "duration_s": plant.duration_s, "shutdown_when_done": plant.shutdown_when_done,
              "wait_for_controllers": plant.wait_for_controllers,
              "min_strain_subscribers": plant.min_strain_subscribers, "startup_timeout_s": plant.startup_timeout_s,
              "hello_after_segments": 1 if spec.generator is not None else 0, **session}
    out = []
    if spec.rig == "emulator":
        rig = spec.plant.rig
        options = {"seed": rig.seed if rig is not None else 0, **spec.target}
        args = ["--port", str(bridge["target_port"])]
        if spec.plant.model_file:
            args += ["--model-file", spec.plant.model_file]
        if "calibration_file" in bridge:
            args += ["--calibration", bridge["calibration_file"]]
        for name, value in options.items():
            values = value if isinstance(value, (list, tuple)) else (value,)  # ((right, left): two arguments)
            args += [f"--{name.replace('_', '-')}", *(str(v) for v in values)]
        out.append(NodeSpec("emulated_target", "tail_rig_bridge", "tail_emulated_target", None, {}, False,
                            arguments=tuple(args), plain=True))
    out.append(NodeSpec("rig_arming", "tail_rig_bridge", "tail_arm_rig", None, {}, False,
                        tool_enclave=OPERATOR_ENCLAVE))
    out.append(NodeSpec("rig_bridge", "tail_rig_bridge", "tail_rig_bridge", None, bridge, False))
    return out


class ProcessGraph:
    """Each rig node in its own process, started from the installed executables.

    Started processes are always stopped by :meth:`close` (SIGINT, then
    SIGTERM, then SIGKILL), also when the graph is left by an exception.
    With ``security`` each node runs in its enclave (module docstring).
    """

    def __init__(self, spec: GraphSpec, env: Mapping[str, str] | None = None, log_dir: str | None = None,
                 security=None):
        spec = spec.with_session()
        self.spec = spec
        self.env = dict(os.environ if env is None else env)
        self.log_dir = log_dir
        self.processes: dict[str, subprocess.Popen] = {}
        self._logs: list = []
        nodes = node_specs(spec)
        if security is not None:
            security.check([node.enclave for node in nodes if not node.plain])
            self.env = security.environment(self.env)
        try:
            for node in nodes:
                if node.plain:
                    self._start(node.name, node.package, node.executable, list(node.arguments))
                    continue
                self._start(node.name, node.package, node.executable,
                            ros_args(node.parameters, node.namespace, node.use_sim_time,
                                     node.enclave if security is not None else None))
        except BaseException:
            self.close()
            raise

    @property
    def end_of_run(self) -> str:
        """The process whose exit ends the run: the plant simulator, or the rig bridge (:data:`END_OF_RUN`)."""
        return END_OF_RUN[self.spec.rig]

    def _start(self, name: str, package: str, executable: str, args: list[str]) -> None:
        out = subprocess.DEVNULL
        if self.log_dir:
            os.makedirs(self.log_dir, exist_ok=True)
            out = open(os.path.join(self.log_dir, f"{name}.log"), "wb")
            self._logs.append(out)
        # (Each ends with this process even when this one is killed: tail_common.process_lifetime.)
        self.processes[name] = subprocess.Popen([executable_path(package, executable), *args],
                                                env=child_environment(self.env), stdout=out,
                                                stderr=subprocess.STDOUT, start_new_session=True)

    def spin_until_plant_exits(self, executor, timeout_s: float, linger_s: float = 1.0) -> int | None:
        """Spin ``executor`` (this process's own nodes, e.g. a collector) until the plant process exits.

        Then keeps spinning ``linger_s`` so that the last messages arrive. Returns the plant's exit
        code, None if it is still running after ``timeout_s``.
        """
        plant = self.processes[self.end_of_run]
        deadline = time.monotonic() + timeout_s
        while plant.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + linger_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        return plant.poll()

    def wait_plant(self, timeout_s: float) -> int | None:
        """Wait for the plant process to exit (it does with ``shutdown_when_done``); its exit code."""
        try:
            return self.processes[self.end_of_run].wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def close(self, grace_s: float = 5.0) -> dict[str, int]:
        """Stop every process; returns their exit codes."""
        codes = {}
        for name, proc in self.processes.items():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            deadline = time.monotonic() + grace_s
            for proc in self.processes.values():
                try:
                    proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            alive = [p for p in self.processes.values() if p.poll() is None]
            if not alive:
                break
            for proc in alive:
                proc.send_signal(sig)
        for name, proc in self.processes.items():
            codes[name] = proc.wait()
        self.processes = {}
        for log in self._logs:
            log.close()
        self._logs = []
        return codes

    def __enter__(self) -> "ProcessGraph":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
