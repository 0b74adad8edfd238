"""The DDS-Security documents of the rig: governance and per-enclave permissions (XML, OMG DDS-Security 1.1).

Both are generated from :mod:`tail_common.access_policy` and signed by the
keystore's permissions CA (:mod:`tail_security.keystore`). The element order
follows the OMG schemas (``omg_shared_ca_governance.xsd`` and
``omg_shared_ca_permissions.xsd``, as ros2/sros2 ships them); SROS2's own
translation of ROS names into DDS topic names is what :func:`dds_topics` does:

==================================  =======================================  =====================================
ROS grant                           publish (DDS topics)                     subscribe (DDS topics)
==================================  =======================================  =====================================
publish topic ``/t``                ``rt/t``
subscribe topic ``/t``                                                       ``rt/t``
serve service ``/s``                ``rr/sReply``                            ``rq/sRequest``
call service ``/s``                 ``rq/sRequest``                          ``rr/sReply``
every participant                   ``ros_discovery_info``                   ``ros_discovery_info``
==================================  =======================================  =====================================

Governance (one for the whole keystore): unauthenticated participants are
not allowed, joining the domain needs valid permissions, discovery and
liveliness are encrypted, every RTPS message is signed (SROS2's default), and
every topic (``*``) has discovery, liveliness, read and write access control,
with metadata and data encrypted (AES-GCM, authenticated): what the issue
calls encrypted and authenticated topics. Permissions: one grant per enclave,
its subject the enclave's certificate subject (``CN=<enclave path>``), valid as
long as the certificate, on the keystore's domain only, and ``DENY`` by
default: what is not granted is refused.
"""

from __future__ import annotations

import datetime
import xml.etree.ElementTree as ElementTree

from tail_common.access_policy import Enclave

__all__ = ["DISCOVERY_TOPIC", "dds_topics", "governance_xml", "permissions_xml", "subject_name", "xml_time"]

#: rmw_dds_common's graph topic (not prefixed): every ROS participant publishes and reads it.
DISCOVERY_TOPIC = "ros_discovery_info"
_XSI = "http://www.w3.org/2001/XMLSchema-instance"


def subject_name(enclave_path: str) -> str:
    """The X.509 subject of an enclave's certificate, as its permissions grant names it."""
    return f"CN={enclave_path}"


def dds_topics(enclave: Enclave) -> tuple[list[str], list[str]]:
    """``(publish, subscribe)``: the DDS topic names (or patterns) the enclave is granted, sorted."""
    publish = {f"rt{t}" for t in enclave.publish} | {f"rr{s}Reply" for s in enclave.serve} | {
        f"rq{s}Request" for s in enclave.call} | {DISCOVERY_TOPIC}
    subscribe = {f"rt{t}" for t in enclave.subscribe} | {f"rq{s}Request" for s in enclave.serve} | {
        f"rr{s}Reply" for s in enclave.call} | {DISCOVERY_TOPIC}
    return sorted(publish), sorted(subscribe)


def xml_time(moment: datetime.datetime) -> str:
    """An XML Schema dateTime in UTC (``2026-01-31T12:00:00``), as the permissions' validity takes it."""
    return moment.astimezone(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")


def _sub(parent, tag: str, text: str | None = None):
    element = ElementTree.SubElement(parent, tag)
    if text is not None:
        element.text = text
    return element


def _document(root) -> bytes:
    ElementTree.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="utf-8") + b"\n"


def _dds_root(schema: str):
    ElementTree.register_namespace("xsi", _XSI)
    root = ElementTree.Element("dds")
    root.set(f"{{{_XSI}}}noNamespaceSchemaLocation", f"http://www.omg.org/spec/DDS-SECURITY/20170901/{schema}")
    return root


def governance_xml(domain_id: int) -> bytes:
    """The governance document (module docstring) for one DDS domain."""
    root = _dds_root("omg_shared_ca_governance.xsd")
    rule = _sub(_sub(root, "domain_access_rules"), "domain_rule")
    _sub(_sub(rule, "domains"), "id", str(domain_id))
    for tag, value in (("allow_unauthenticated_participants", "false"), ("enable_join_access_control", "true"),
                       ("discovery_protection_kind", "ENCRYPT"), ("liveliness_protection_kind", "ENCRYPT"),
                       ("rtps_protection_kind", "SIGN")):
        _sub(rule, tag, value)
    topic = _sub(_sub(rule, "topic_access_rules"), "topic_rule")
    for tag, value in (("topic_expression", "*"), ("enable_discovery_protection", "true"),
                       ("enable_liveliness_protection", "true"), ("enable_read_access_control", "true"),
                       ("enable_write_access_control", "true"), ("metadata_protection_kind", "ENCRYPT"),
                       ("data_protection_kind", "ENCRYPT")):
        _sub(topic, tag, value)
    return _document(root)


def permissions_xml(enclave: Enclave, domain_id: int, not_before: datetime.datetime,
                    not_after: datetime.datetime) -> bytes:
    """The permissions document of one enclave (module docstring)."""
    root = _dds_root("omg_shared_ca_permissions.xsd")
    grant = _sub(_sub(root, "permissions"), "grant")
    grant.set("name", enclave.path)
    _sub(grant, "subject_name", subject_name(enclave.path))
    validity = _sub(grant, "validity")
    _sub(validity, "not_before", xml_time(not_before))
    _sub(validity, "not_after", xml_time(not_after))
    rule = _sub(grant, "allow_rule")
    _sub(_sub(rule, "domains"), "id", str(domain_id))
    for tag, topics in zip(("publish", "subscribe"), dds_topics(enclave)):
        listing = _sub(_sub(rule, tag), "topics")
        for name in topics:
            _sub(listing, "topic", name)
    _sub(grant, "default", "DENY")
    return _document(root)
