"""The rig's topics and services: names, message types and content (the only place they are defined).

Messages are common_interfaces types only (docs/node_graph.md):

=========================  ==============================  =========================================
topic                      type                            content
=========================  ==============================  =========================================
``<tail>_tail/strain``     ``sensor_msgs/JointState``      ``position[0]`` measured strain (ue),
                                                           ``effort[0]`` measured excitation force
                                                           on the tail (ue/s^2); stamp = t_k
``<tail>_tail/command``    ``sensor_msgs/JointState``      ``effort[0]`` PZT voltage (V); stamp = the
                                                           t_k of the strain sample it answers
``<tail>_tail/power``      ``geometry_msgs/Vector3Stamped`` PZT power (W): ``x`` V C dV/dt, ``y`` mean
                                                           and ``z`` peak |P| over a window
``<tail>_tail/enable``     ``std_srvs/SetBool`` (service)  the controller's law output on/off
``/base/accel``            ``geometry_msgs/AccelStamped``  ``accel.linear.z`` base acceleration, m/s^2
``/clock``                 ``rosgraph_msgs/Clock``         rig time (the plant is the clock)
``/excitation/segments``   ``std_msgs/String``             JSON excitation segments (see segments.py)
``/excitation/progress``   ``std_msgs/String``             JSON progress of the program
``/excitation/program``    ``std_msgs/String``             JSON program the generator runs (latched)
``/rig/description``       ``std_msgs/String``             JSON rig description (latched; rig_description.py)
``/diagnostics``           ``diagnostic_msgs/DiagnosticArray``  rates, timeouts, faults
``/rig/sample_ack``        ``std_msgs/Header``             a pacing subscriber's newest sample taken on
                                                           every sample topic (stamp; frame_id = who)
``/identification/result`` ``std_msgs/String``             JSON identified parameters (latched)
``/identification/identify`` ``std_srvs/Trigger`` (service) run the identification now
``/cbc/points``            ``std_msgs/String``             JSON points of a control-based continuation
                                                           (one per point, with its iterations)
=========================  ==============================  =========================================

``JointState`` is used as "a stamped, named, generalized coordinate": each
tail's first bending mode is one coordinate, its name is the tail's
(``right_tail``), position is its gage strain and effort the force on it (a
command's effort is the drive voltage, as simulators such as Isaac Sim take
``JointState`` commands). Strain and voltage keep their documented model
units (ue, V); acceleration is published in SI (m/s^2).
"""

from __future__ import annotations

from .parameters import TAILS

__all__ = [
    "strain_topic",
    "command_topic",
    "power_topic",
    "enable_service",
    "tail_namespace",
    "BASE_ACCEL_TOPIC",
    "CLOCK_TOPIC",
    "DIAGNOSTICS_TOPIC",
    "SEGMENTS_TOPIC",
    "PROGRESS_TOPIC",
    "PROGRESS_SCHEMA",
    "PROGRAM_TOPIC",
    "PROGRAM_SCHEMA",
    "RIG_DESCRIPTION_TOPIC",
    "SAMPLE_ACK_TOPIC",
    "IDENTIFICATION_RESULT_TOPIC",
    "IDENTIFY_SERVICE",
    "CBC_POINTS_TOPIC",
    "CBC_POINT_SCHEMA",
    "AUDIT_TOPIC",
    "AUDIT_SCHEMA",
    "ARM_SERVICE",
    "ESTOP_SERVICE",
    "ESTOP_TOPIC",
]

BASE_ACCEL_TOPIC = "/base/accel"
CLOCK_TOPIC = "/clock"
DIAGNOSTICS_TOPIC = "/diagnostics"
#: The rig's description (JSON in std_msgs/String, latched): see :mod:`tail_common.rig_description`.
RIG_DESCRIPTION_TOPIC = "/rig/description"
#: Sample acknowledgements (std_msgs/Header: stamp = the newest sample instant taken on every sample topic,
#: frame_id = the acknowledging node): a lockstep plant with ``pacing_subscribers`` never runs more than its
#: window ahead of them (back-pressure for runs with no controller in the loop).
SAMPLE_ACK_TOPIC = "/rig/sample_ack"
SEGMENTS_TOPIC = "/excitation/segments"
PROGRESS_TOPIC = "/excitation/progress"
#: Schema of a progress report (JSON in std_msgs/String): step, stage, time left, ``done``.
PROGRESS_SCHEMA = "tail_excitation_progress/1"
#: The program the generator runs (JSON in std_msgs/String, latched), for the recorder's metadata.
PROGRAM_TOPIC = "/excitation/program"
#: Schema of the program document: ``{"schema": PROGRAM_SCHEMA, "program": <program mapping>}``.
PROGRAM_SCHEMA = "tail_excitation_program/1"
#: The identification node's results (JSON in std_msgs/String, latched) and its service (std_srvs/Trigger).
IDENTIFICATION_RESULT_TOPIC = "/identification/result"
IDENTIFY_SERVICE = "/identification/identify"
#: Points of a control-based continuation run (JSON in std_msgs/String, reliable, latched), one message per point.
CBC_POINTS_TOPIC = "/cbc/points"
#: Schema of a point document (tail_controllers.cbc_driver.CBCPoint.to_document).
CBC_POINT_SCHEMA = "tail_cbc_point/1"
#: The audit log (JSON in std_msgs/String, reliable): one message per answered request to a node's audited
#: services (set_parameters, enable, stop), with the caller's node name (tail_common.ros.parameter_guard).
AUDIT_TOPIC = "/rig/audit"
#: Schema of an audit entry: ``t_ns`` (the node's clock: rig time under sim time), ``node``, ``service``,
#: ``caller``, ``request``, ``response`` (one-line summaries), ``line`` (the logged line).
AUDIT_SCHEMA = "tail_audit/1"
#: The rig bridge's safety interface: arm (std_srvs/SetBool: true arms, false ramps to 0 V and disarms), the
#: e-stop service (std_srvs/Trigger) and the e-stop topic (std_msgs/Bool, true = e-stop).
ARM_SERVICE = "/rig/arm"
ESTOP_SERVICE = "/rig/estop"
ESTOP_TOPIC = "/rig/estop"


def tail_namespace(tail: str) -> str:
    """Namespace of a tail's topics and controller: ``/right_tail`` or ``/left_tail``."""
    if tail not in TAILS:
        raise ValueError(f"tail {tail!r} is unknown; accepted: {', '.join(TAILS)}")
    return f"/{tail}_tail"


def strain_topic(tail: str) -> str:
    """Absolute strain topic of a tail."""
    return f"{tail_namespace(tail)}/strain"


def command_topic(tail: str) -> str:
    """Absolute actuator-command topic of a tail."""
    return f"{tail_namespace(tail)}/command"


def power_topic(tail: str) -> str:
    """Absolute actuator-power topic of a tail (published by its controller)."""
    return f"{tail_namespace(tail)}/power"


def enable_service(tail: str) -> str:
    """Absolute enable service of a tail's controller."""
    return f"{tail_namespace(tail)}/enable"
