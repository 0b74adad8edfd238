"""Read-only rig facts and an audit log of who asked a node to change something.

:func:`guard_parameters` does two things for a node, both decided by
:mod:`tail_common.access_policy`:

* **read-only after start**: a change to any declared parameter the policy
  does not list as run-time writable for this node (:func:`~tail_common.access_policy.writable_parameters`)
  is refused with one line naming it and the writable ones -- ``use_sim_time``
  too, which rclpy declares writable on every node. Parameters the node
  declares with ``read_only`` are refused by rclpy before this check.
* **an audit log with the caller's node name**: rclpy hands a service
  callback the request without its header (neither the
  ``SingleThreadedExecutor`` nor the ``EventsExecutor`` the nodes run on
  passes it), so a parameter callback cannot know who called. What rclpy
  does offer is service introspection (rcl's ``<service>/_service_event``
  topic): the node turns it on, with contents, for its ``set_parameters`` and
  ``set_parameters_atomically`` services and for the services named in
  ``audited`` (the controller's ``enable``, the recorder's ``stop``), reads its
  own events, and logs one line per answered request: the service, the
  caller, what was asked and what was answered, e.g. ``set_parameters from
  /_ros2cli_4242: law = 'ppf' -> set; safety.voltage_limit_v = 1000.0 ->
  refused (parameter safety.voltage_limit_v cannot be set because it is read-only)``.
  The same entry goes out on :data:`~tail_common.topics.AUDIT_TOPIC` as a JSON
  document (:data:`~tail_common.topics.AUDIT_SCHEMA`: time on the node's
  clock, node, service, caller, request, answer), which the recorder records
  by default: the bag holds who changed what and when, beside
  ``/parameter_events`` (what changed, without the caller).

  The caller is found by the client's id in the event (for Fast DDS the GUID
  of the client's reply reader) among the endpoints of the service's request
  and reply topics on the ROS graph; a client that is not (or no longer) on the
  graph is logged by its DDS participant prefix, ``unknown node (participant
  01.0f.a2...)``. What that name is worth: a node's name is what its process
  declares, not what it proves; with DDS-Security the caller's process holds
  a key of an enclave allowed to call the service (README, Trust model), and
  without it anyone on the domain can call -- and could publish fake events on
  the event topic, which the node would log too.
"""

from __future__ import annotations

import collections
from typing import Iterable

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.service_introspection import ServiceIntrospectionState
from service_msgs.msg import ServiceEventInfo
from std_msgs.msg import String

from ..access_policy import is_writable, service_event_topic, writable_parameters
from ..json_documents import encode_document
from ..topics import AUDIT_SCHEMA, AUDIT_TOPIC

__all__ = ["guard_parameters", "ParameterAudit", "describe_request", "describe_response", "AUDIT_QOS"]

#: Requests kept while their answer is awaited (a flood of unanswered requests cannot grow the node).
MAX_PENDING = 64
_EVENT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
#: QoS of the audit topic (its owner: the recorder subscribes with it).
AUDIT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _value_text(value) -> str:
    if hasattr(value, "tolist"):
        value = value.tolist()
    return repr(value)


def describe_request(request) -> str:
    """One-line summary of a set_parameters / set_parameters_atomically / SetBool / Trigger request."""
    if hasattr(request, "parameters"):
        return ", ".join(f"{p.name} = {_value_text(Parameter.from_parameter_msg(p).value)}"
                         for p in request.parameters) or "(no parameters)"
    if hasattr(request, "data"):
        return f"data = {request.data!r}"
    return "(request)"


def _result_text(result) -> str:
    return "set" if result.successful else f"refused ({result.reason})"


def describe_response(request, response) -> str:
    """One-line summary of the answer, per parameter for set_parameters."""
    if request is not None and hasattr(response, "results") and hasattr(request, "parameters"):
        return "; ".join(f"{p.name} -> {_result_text(r)}" for p, r in zip(request.parameters, response.results))
    if hasattr(response, "result"):
        return _result_text(response.result)
    if hasattr(response, "success"):
        return f"{'success' if response.success else 'failure'}: {response.message}"
    return "(answered)"


def _gid_hex(gid: Iterable[int]) -> str:
    return bytes(gid).hex()


class ParameterAudit:
    """The audit log of one node's services (module docstring); :func:`guard_parameters` builds it.

    Attributes
    ----------
    entries : the logged lines, newest last (also in the node's log)
    """

    def __init__(self, node, services):
        self.node = node
        self.entries: list[str] = []
        self._pending: collections.OrderedDict = collections.OrderedDict()
        self._subscriptions = []
        self._publisher = node.create_publisher(String, AUDIT_TOPIC, AUDIT_QOS)
        for service in services:
            self.audit(service)

    def audit(self, service) -> None:
        """Log every request to ``service`` (an rclpy Service of this node) with its caller."""
        name = self.node.resolve_service_name(service.srv_name)
        service.configure_introspection(self.node.get_clock(), _EVENT_QOS, ServiceIntrospectionState.CONTENTS)
        self._subscriptions.append(self.node.create_subscription(
            service.srv_type.Event, service_event_topic(name), lambda msg, name=name: self._on_event(name, msg),
            _EVENT_QOS))

    def caller(self, service: str, client_gid) -> str:
        """Node name of the client with ``client_gid`` on ``service``'s topics, or its participant prefix."""
        gid = _gid_hex(client_gid)
        endpoints = (self.node.get_subscriptions_info_by_topic(f"rr{service}Reply", no_mangle=True)
                     + self.node.get_publishers_info_by_topic(f"rq{service}Request", no_mangle=True))
        for info in endpoints:
            if _gid_hex(info.endpoint_gid)[:len(gid)] == gid:
                return _fqn(info)
        prefix = gid[:24]  # (the DDS GUID prefix: the client's participant, one per process or context)
        same = sorted({_fqn(info) for info in endpoints if _gid_hex(info.endpoint_gid).startswith(prefix)})
        if same:
            return " or ".join(same)
        return f"unknown node (participant {'.'.join(prefix[i:i + 2] for i in range(0, len(prefix), 2))})"

    def _on_event(self, service: str, msg) -> None:
        key = (_gid_hex(msg.info.client_gid), msg.info.sequence_number)
        if msg.info.event_type == ServiceEventInfo.REQUEST_RECEIVED:
            self._pending[key] = (self.caller(service, msg.info.client_gid), msg.request[0] if msg.request else None)
            while len(self._pending) > MAX_PENDING:
                self._pending.popitem(last=False)
        elif msg.info.event_type == ServiceEventInfo.RESPONSE_SENT:
            caller, request = self._pending.pop(key, (self.caller(service, msg.info.client_gid), None))
            asked = describe_request(request) if request is not None else "(request not seen)"
            answered = describe_response(request, msg.response[0]) if msg.response else "(no response content)"
            line = f"{service.rsplit('/', 1)[-1]} from {caller}: {asked} -> {answered}"
            self.entries.append(line)
            del self.entries[:-MAX_PENDING]
            self.node.get_logger().info(line)
            self._publisher.publish(String(data=encode_document(AUDIT_SCHEMA, {
                "t_ns": self.node.get_clock().now().nanoseconds, "node": self.node.get_fully_qualified_name(),
                "service": service, "caller": caller, "request": asked, "response": answered, "line": line})))


def _fqn(info) -> str:
    ns = info.node_namespace.rstrip("/")
    return f"{ns}/{info.node_name}"


def guard_parameters(node, audited: Iterable = ()) -> ParameterAudit:
    """Refuse changes to what is not run-time writable for ``node``, and audit its services (module docstring).

    Call it once the node has declared its parameters. ``audited``: further
    services of the node (rclpy Service objects) whose callers are logged.
    """
    name = node.get_name()
    writable = writable_parameters(name)
    allowed = ", ".join(writable) if writable else "none"

    def refuse_read_only(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if node.has_parameter(p.name) and not is_writable(name, p.name):
                return SetParametersResult(successful=False, reason=(
                    f"{p.name} is read-only while {node.get_fully_qualified_name()} runs (a fact of the rig or "
                    f"of its start: restart the node to change it); writable at run time: {allowed}"))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse_read_only)
    own = [s for s in node.services if s.srv_name.rsplit("/", 1)[-1] in ("set_parameters", "set_parameters_atomically")]
    return ParameterAudit(node, [*own, *audited])
