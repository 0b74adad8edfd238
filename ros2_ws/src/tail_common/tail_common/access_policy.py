"""Who may do what on the rig's graph: the one owner of the access policy (ROS-free).

Two readers take their decisions from here and from nowhere else:

* the nodes (through :mod:`tail_common.ros.parameter_guard`): which of their
  parameters may change while they run (:func:`writable_parameters`) -- every
  other parameter is a fact of the rig or of the node's start and is refused
  after start, ``use_sim_time`` included;
* the keystore generator (``tail_security``): which enclave (a DDS-Security
  identity: a certificate and a signed permissions document) may publish or
  subscribe which topic, serve or call which service (:data:`ENCLAVES`).

The graph has one enclave per role, after the rig's node graph:

=============================  ==================================================================
enclave                        runs
=============================  ==================================================================
``/tail_rig/plant``            the plant simulator, or the rig bridge that replaces it (``/rig_bridge``)
``/tail_rig/generator``        the excitation generator
``/tail_rig/right_controller`` the right tail's controller (``/right_tail/tail_controller``)
``/tail_rig/left_controller``  the left tail's controller (``/left_tail/tail_controller``)
``/tail_rig/recorder``         the bag recorder
``/tail_rig/identification``   the identification node
``/tail_rig/cbc_driver``       the control-based continuation driver (``/cbc_driver``), which takes the
                               generator's place in a CBC run
``/tail_rig/monitor``          read-only tools: the main job's and the runner's monitor, collectors,
                               ``ros2 topic echo``, ``ros2 param get``
``/tail_rig/operator``         the operator's tools: ``ros2 param set`` on a controller, its
                               ``enable`` service, the recorder's ``stop``, ``/identification/identify``,
                               the bridge's ``/rig/arm`` and ``/rig/estop`` (service and topic)
=============================  ==================================================================

Least privilege, as the issue states it: only the generator publishes segments
(and the program and its progress) -- or, in a control-based continuation run,
the CBC driver, which is the excitation source there and publishes nothing
else but its points; only a tail's controller publishes that
tail's command (and power); only the plant (or bridge) publishes strain, the
base acceleration, the clock and the rig description; only the operator may
set a controller's parameters or call ``enable``, the recorder's ``stop`` or
the identification. Choices the issue leaves open, named here:

* arming the bridge and its e-stop are the operator's (an e-stop is as much
  a command to the rig as an arm; the lab's hardware e-stop, which cuts the
  amplifiers, is outside the graph and needs no permission);
* the **bag player** has no enclave: replaying a bag publishes strain and
  commands, which on a secured rig only the plant and the controllers may do;
  replays run on a domain of their own (or with security off);
* everybody may read the public facts (``/rig/description``, ``/clock``,
  ``/excitation/segments``) and publish ``/diagnostics``, ``/rosout``,
  ``/parameter_events`` and the audit log ``/rig/audit``; reading a node's parameters (``get_parameters``,
  ``list_parameters``, ``describe_parameters``, ``get_parameter_types``) is
  allowed to the recorder (the bag's metadata), the monitor and the operator;
* every node serves its own parameter services and type description, and
  publishes and reads its own service-introspection events (the audit log of
  :mod:`tail_common.ros.parameter_guard`);
* the in-process graph is one DDS participant with one identity: it cannot be
  split into enclaves, so a secured rig runs every node in its own process.

Names are ROS names (absolute); a ``*`` matches any characters, ``/``
included (DDS-Security's fnmatch topic expressions). ``tail_security``
translates them into DDS topic names (``rt/``, ``rq/...Request``,
``rr/...Reply``).
"""

from __future__ import annotations

import dataclasses
import fnmatch

from .parameters import TAILS
from .topics import (ARM_SERVICE, AUDIT_TOPIC, BASE_ACCEL_TOPIC, CBC_POINTS_TOPIC, CLOCK_TOPIC, DIAGNOSTICS_TOPIC,
                     ESTOP_SERVICE, ESTOP_TOPIC, IDENTIFICATION_RESULT_TOPIC, IDENTIFY_SERVICE, PROGRAM_TOPIC,
                     PROGRESS_TOPIC, RIG_DESCRIPTION_TOPIC, SEGMENTS_TOPIC, command_topic, enable_service, power_topic,
                     strain_topic)

__all__ = ["Enclave", "ENCLAVES", "ENCLAVE_ROOT", "PARAMETER_SERVICES", "READ_PARAMETER_SERVICES",
           "RUN_TIME_WRITABLE", "PARAMETER_EVENTS_TOPIC", "ROSOUT_TOPIC", "RECORDER_STOP_SERVICE",
           "RECORDER_STATUS_SERVICE", "TOOL_NODES", "enclave_of_node", "writable_parameters", "is_writable",
           "service_event_topic"]

#: Every enclave of the rig lives under this path in the keystore (``enclaves/tail_rig/...``).
ENCLAVE_ROOT = "/tail_rig"
PARAMETER_EVENTS_TOPIC = "/parameter_events"
ROSOUT_TOPIC = "/rosout"
RECORDER_STOP_SERVICE = "/bag_recorder/stop"
RECORDER_STATUS_SERVICE = "/bag_recorder/status"
#: The parameter services every rclpy node serves (``<node>/<service>``).
PARAMETER_SERVICES = ("describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
                      "set_parameters", "set_parameters_atomically")
#: Those that only read.
READ_PARAMETER_SERVICES = ("describe_parameters", "get_parameter_types", "get_parameters", "list_parameters")
#: Jazzy nodes also serve their message types' descriptions (``start_type_description_service``).
TYPE_DESCRIPTION_SERVICE = "get_type_description"

#: Parameters that may change while a node runs, by node name (fnmatch patterns over parameter names); a node
#: not listed has none. The controller's run-time settings are its reason to exist (laws and gains chosen and
#: tuned while the rig runs, by an operator or the program's ``controller`` events, which the node mirrors into
#: these parameters); its setup (limits, tail, model, rate, watchdog, power) and ``use_sim_time`` are not.
RUN_TIME_WRITABLE: dict[str, tuple[str, ...]] = {
    "tail_controller": ("law", "enabled", "transfer_time_s", "velocity.*", "linear_velocity.*", "cubic_velocity.*",
                        "ppf.*", "saturation.*", "tracker.*", "neural.*", "cbc.*"),
}


def service_event_topic(service: str) -> str:
    """The topic a service's introspection events go to (rcl's ``<service>/_service_event``)."""
    return f"{service}/_service_event"


def writable_parameters(node_name: str) -> tuple[str, ...]:
    """Patterns of the parameters node ``node_name`` (its name, not namespace) may change while it runs."""
    return RUN_TIME_WRITABLE.get(node_name, ())


def is_writable(node_name: str, parameter: str) -> bool:
    """True if ``parameter`` of node ``node_name`` may change while the node runs."""
    return any(fnmatch.fnmatchcase(parameter, pattern) for pattern in writable_parameters(node_name))


@dataclasses.dataclass(frozen=True)
class Enclave:
    """One DDS-Security identity of the rig and what it is granted (ROS names; module docstring).

    Attributes
    ----------
    path : enclave path (``--ros-args --enclave PATH``; the keystore's ``enclaves/PATH``)
    role : what runs in it, one line
    nodes : fully qualified names of the nodes it runs (each serves its own parameter services)
    publish, subscribe : topics
    serve, call : services
    """

    path: str
    role: str
    nodes: tuple[str, ...] = ()
    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    serve: tuple[str, ...] = ()
    call: tuple[str, ...] = ()


#: Nodes of the tools (monitor and operator enclaves): this project's monitors and the bridge's arming step
#: (``tail_arm_rig``, in the operator enclave), and ros2cli's (``ros2 param``,
#: ``ros2 service``, ``ros2 topic``: ``/_ros2cli_<pid>``, without parameter services).
TOOL_NODES = ("/experiment_monitor", "/sample_collector", "/rig_arming", "/_ros2cli_*")
#: What every participant of the rig does whatever its role.
_PUBLIC_READ = (RIG_DESCRIPTION_TOPIC, CLOCK_TOPIC, SEGMENTS_TOPIC)
_PLUMBING_PUBLISH = (ROSOUT_TOPIC, PARAMETER_EVENTS_TOPIC, DIAGNOSTICS_TOPIC, AUDIT_TOPIC)
_EVERY_TOPIC = "/*"
_READ_EVERY_NODE = tuple(f"/*/{s}" for s in READ_PARAMETER_SERVICES)


def _own(nodes: tuple[str, ...]) -> tuple[str, ...]:
    """Services a node serves for itself: its parameters and type description."""
    return tuple(f"{n}/{s}" for n in nodes for s in PARAMETER_SERVICES + (TYPE_DESCRIPTION_SERVICE,))


def _own_events(nodes: tuple[str, ...], audited: tuple[str, ...]) -> tuple[str, ...]:
    """Introspection-event topics of a node's audited services (published and read by itself)."""
    return tuple(service_event_topic(s) for s in audited) + tuple(
        service_event_topic(f"{n}/{s}") for n in nodes for s in ("set_parameters", "set_parameters_atomically"))


def _tool_services() -> tuple[str, ...]:
    """What a tool serves: its own parameters (our monitors), ros2cli's nodes only their type descriptions."""
    return _own(TOOL_NODES[:-1]) + (f"{TOOL_NODES[-1]}/{TYPE_DESCRIPTION_SERVICE}",)


def _controller(tail: str) -> Enclave:
    ns = f"/{tail}_tail"
    node = f"{ns}/tail_controller"
    events = _own_events((node,), (enable_service(tail),))
    return Enclave(f"{ENCLAVE_ROOT}/{tail}_controller", f"the {tail} tail's controller", (node,),
                   publish=(command_topic(tail), power_topic(tail)) + _PLUMBING_PUBLISH + events,
                   subscribe=(strain_topic(tail),) + _PUBLIC_READ + events,
                   serve=_own((node,)) + (enable_service(tail),))


def _build() -> dict[str, Enclave]:
    strain = tuple(strain_topic(t) for t in TAILS)
    commands = tuple(command_topic(t) for t in TAILS)
    controllers = tuple(f"/{t}_tail/tail_controller" for t in TAILS)
    operator_calls = (tuple(f"{c}/{s}" for c in controllers for s in ("set_parameters", "set_parameters_atomically"))
                      + tuple(enable_service(t) for t in TAILS)
                      + (RECORDER_STOP_SERVICE, RECORDER_STATUS_SERVICE, IDENTIFY_SERVICE, ARM_SERVICE, ESTOP_SERVICE)
                      + _READ_EVERY_NODE)
    recorder_events = _own_events(("/bag_recorder",), (RECORDER_STOP_SERVICE,))
    plant_nodes = ("/plant_simulator", "/rig_bridge")
    enclaves = [
        Enclave(f"{ENCLAVE_ROOT}/plant", "the plant simulator or the rig bridge", plant_nodes,
                publish=strain + (BASE_ACCEL_TOPIC, CLOCK_TOPIC, RIG_DESCRIPTION_TOPIC) + _PLUMBING_PUBLISH
                + _own_events(plant_nodes, ()),
                subscribe=commands + (ESTOP_TOPIC,) + _PUBLIC_READ + _own_events(plant_nodes, ()),
                serve=_own(plant_nodes) + (ARM_SERVICE, ESTOP_SERVICE)),
        Enclave(f"{ENCLAVE_ROOT}/generator", "the excitation generator", ("/excitation_generator",),
                publish=(SEGMENTS_TOPIC, PROGRESS_TOPIC, PROGRAM_TOPIC) + _PLUMBING_PUBLISH
                + _own_events(("/excitation_generator",), ()),
                subscribe=_PUBLIC_READ + _own_events(("/excitation_generator",), ()),
                serve=_own(("/excitation_generator",))),
        *(_controller(t) for t in TAILS),
        Enclave(f"{ENCLAVE_ROOT}/recorder", "the bag recorder (reads every topic and every node's parameters)",
                ("/bag_recorder",),
                publish=_PLUMBING_PUBLISH + recorder_events,
                subscribe=(_EVERY_TOPIC,),
                serve=_own(("/bag_recorder",)) + (RECORDER_STOP_SERVICE, RECORDER_STATUS_SERVICE),
                call=_READ_EVERY_NODE),
        Enclave(f"{ENCLAVE_ROOT}/identification", "the identification node", ("/identification",),
                publish=(IDENTIFICATION_RESULT_TOPIC,) + _PLUMBING_PUBLISH + _own_events(("/identification",), ()),
                subscribe=strain + (BASE_ACCEL_TOPIC, PROGRESS_TOPIC) + _PUBLIC_READ
                + _own_events(("/identification",), ()),
                serve=_own(("/identification",)) + (IDENTIFY_SERVICE,)),
        Enclave(f"{ENCLAVE_ROOT}/cbc_driver", "the control-based continuation driver (the generator's place in a "
                "CBC run)", ("/cbc_driver",),
                publish=(SEGMENTS_TOPIC, CBC_POINTS_TOPIC) + _PLUMBING_PUBLISH + _own_events(("/cbc_driver",), ()),
                subscribe=strain + commands + _PUBLIC_READ + _own_events(("/cbc_driver",), ()),
                serve=_own(("/cbc_driver",))),
        Enclave(f"{ENCLAVE_ROOT}/monitor", "read-only tools: monitors, collectors, topic echo, param get",
                TOOL_NODES, publish=_PLUMBING_PUBLISH, subscribe=(_EVERY_TOPIC,), serve=_tool_services(),
                call=_READ_EVERY_NODE + (RECORDER_STATUS_SERVICE,)),
        Enclave(f"{ENCLAVE_ROOT}/operator", "the operator's tools: param set on a controller, enable, stop, identify, "
                "the bridge's arm and e-stop", TOOL_NODES, publish=_PLUMBING_PUBLISH + (ESTOP_TOPIC,),
                subscribe=(_EVERY_TOPIC,), serve=_tool_services(), call=operator_calls),
    ]
    return {e.path: e for e in enclaves}


#: The rig's enclaves by path (module docstring).
ENCLAVES: dict[str, Enclave] = _build()


def enclave_of_node(fully_qualified_name: str) -> str:
    """The enclave a rig node runs in (``/right_tail/tail_controller`` -> ``/tail_rig/right_controller``)."""
    for e in ENCLAVES.values():
        if fully_qualified_name in e.nodes:
            return e.path
    raise KeyError(f"node {fully_qualified_name!r} has no enclave of its own in the rig's policy "
                   f"(rig nodes: {', '.join(n for e in ENCLAVES.values() for n in e.nodes)})")
