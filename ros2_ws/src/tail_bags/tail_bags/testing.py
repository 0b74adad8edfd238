"""Shared pieces of the bag tests (not a test module): Jazzy's metadata rules, stand-in nodes, synthetic bags."""

from __future__ import annotations

import pathlib
import time

import numpy as np
import rclpy
import yaml
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from sensor_msgs.msg import JointState

from tail_bags.writer import typestore
from tail_common.ros.node_main import make_executor
from tail_common.ros.qos import LOCKSTEP_QOS
from tail_common.topics import command_topic, strain_topic

# -- rosbag2 (Jazzy) metadata.yaml, version 9 ---------------------------------------------------------
# What rosbag2_storage's YAML decoder (yaml.hpp, qos.cpp, Jazzy) reads for version 9, and the strings
# rmw's qos_string_conversions accept for each policy.
_POLICIES = {
    "history": {"system_default", "keep_last", "keep_all", "unknown"},
    "reliability": {"system_default", "reliable", "best_effort", "unknown", "best_available"},
    "durability": {"system_default", "transient_local", "volatile", "unknown", "best_available"},
    "liveliness": {"system_default", "automatic", "manual_by_topic", "unknown", "best_available"},
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def _uint(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def jazzy_metadata_problems(bag: pathlib.Path) -> list[str]:
    """Everything in ``bag/metadata.yaml`` that Jazzy's rosbag2 would refuse or misread (empty = valid)."""
    problems = []
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        return ["no rosbag2_bagfile_information mapping"]
    if info.get("version") != 9:
        problems.append(f"version {info.get('version')!r} is not 9 (Jazzy)")
    for key, check in (("storage_identifier", lambda v: v == "mcap"), ("message_count", _uint),
                       ("compression_format", lambda v: isinstance(v, str)),
                       ("compression_mode", lambda v: isinstance(v, str)), ("ros_distro", lambda v: isinstance(v, str)),
                       ("relative_file_paths", lambda v: isinstance(v, list) and all(isinstance(p, str) for p in v))):
        if key not in info or not check(info[key]):
            problems.append(f"{key} = {info.get(key)!r} is missing or invalid")
    if not _uint((info.get("duration") or {}).get("nanoseconds")):
        problems.append("duration.nanoseconds is missing or not an unsigned integer")
    if not _uint((info.get("starting_time") or {}).get("nanoseconds_since_epoch")):
        problems.append("starting_time.nanoseconds_since_epoch is missing or not an unsigned integer")
    custom = info.get("custom_data")
    if custom is not None and not (isinstance(custom, dict) and all(isinstance(k, str) and isinstance(v, str)
                                                                    for k, v in custom.items())):
        problems.append("custom_data is not a map of strings to strings")
    topic_total = 0
    for i, entry in enumerate(info.get("topics_with_message_count") or []):
        meta = entry.get("topic_metadata", {})
        for key in ("name", "type", "serialization_format", "type_description_hash"):
            if not isinstance(meta.get(key), str):
                problems.append(f"topic {i}: {key} missing or not text")
        if not _uint(entry.get("message_count")):
            problems.append(f"topic {i}: message_count missing or invalid")
        else:
            topic_total += entry["message_count"]
        profiles = meta.get("offered_qos_profiles")
        if not isinstance(profiles, list):
            problems.append(f"topic {meta.get('name')}: offered_qos_profiles is not a sequence (version 9 needs one)")
            continue
        for q in profiles:
            for policy, accepted in _POLICIES.items():
                if q.get(policy) not in accepted:
                    problems.append(f"topic {meta.get('name')}: {policy} = {q.get(policy)!r} is not an rmw name")
            if not _uint(q.get("depth")):
                problems.append(f"topic {meta.get('name')}: depth invalid")
            for d in _DURATIONS:
                if not (isinstance(q.get(d), dict) and _uint(q[d].get("sec")) and _uint(q[d].get("nsec"))):
                    problems.append(f"topic {meta.get('name')}: {d} is not {{sec, nsec}}")
            if not isinstance(q.get("avoid_ros_namespace_conventions"), bool):
                problems.append(f"topic {meta.get('name')}: avoid_ros_namespace_conventions is not a bool")
    files = info.get("files") or []
    if [f.get("path") for f in files] != info.get("relative_file_paths"):
        problems.append("files[].path differ from relative_file_paths")
    for f in files:
        if not (bag / str(f.get("path"))).is_file():
            problems.append(f"file {f.get('path')} does not exist")
        if not (_uint(f.get("message_count")) and _uint((f.get("duration") or {}).get("nanoseconds"))
                and _uint((f.get("starting_time") or {}).get("nanoseconds_since_epoch"))):
            problems.append(f"file {f.get('path')}: fields missing or invalid")
    if files and sum(f.get("message_count", 0) for f in files) != info.get("message_count"):
        problems.append("files' message counts do not add up to message_count")
    if topic_total != info.get("message_count"):
        problems.append("topics' message counts do not add up to message_count")
    return problems


# -- stand-in nodes ----------------------------------------------------------------------------------
class EchoController(Node):
    """A pass-through controller: answers each strain sample of its tail with ``voltage_v`` (lockstep contract)."""

    def __init__(self, tail: str, context, voltage_v: float = 0.0):
        super().__init__(f"{tail}_echo_controller", context=context)
        pub = self.create_publisher(JointState, command_topic(tail), LOCKSTEP_QOS)
        self.create_subscription(
            JointState, strain_topic(tail),
            lambda m: pub.publish(JointState(header=m.header, name=m.name, effort=[voltage_v])), LOCKSTEP_QOS)


class RawCapture(Node):
    """Keeps every message of some topics as the bytes that arrived, in arrival order (the reference)."""

    def __init__(self, context, topics: dict):
        super().__init__("raw_capture", context=context)
        self.messages: dict[str, list[bytes]] = {t: [] for t in topics}
        for topic, (cls, qos) in topics.items():
            request = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000, reliability=qos.reliability,
                                 durability=qos.durability)
            self.create_subscription(cls, topic, self.messages[topic].append, request, raw=True)


class RosContext:
    """A private ROS context with one executor, for nodes outside a rig graph."""

    def __init__(self, domain):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.executor = make_executor(self.context)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, condition, timeout_s=60.0):
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline, "timed out"
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()
        rclpy.shutdown(context=self.context)


# -- synthetic messages, serialized by rosbags (exact CDR; rclpy's serialize_message pads the end) -------
def cdr(msgtype: str, **fields) -> bytes:
    """Serialized message of ``msgtype`` with ``fields`` (rosbags' message classes)."""
    store = typestore()
    return bytes(store.serialize_cdr(store.types[msgtype](**fields), msgtype))


def header(t_ns: int, frame: str = ""):
    """A std_msgs/Header stamped ``t_ns``."""
    store = typestore()
    stamp = store.types["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    return store.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def joint_state_bytes(tail: str, t_ns: int, position: float | None, effort: float, frame: str = "",
                      names: tuple = ()) -> bytes:
    """A serialized JointState like the rig's (strain if ``position`` is given, else a command)."""
    names = list(names) or [f"{tail}_tail"]
    pos = [] if position is None else [position] * len(names)
    return cdr("sensor_msgs/msg/JointState", header=header(t_ns, frame), name=names,
               position=np.array(pos, dtype=np.float64), velocity=np.array([], dtype=np.float64),
               effort=np.array([effort] * len(names), dtype=np.float64))


def string_bytes(text: str) -> bytes:
    """A serialized std_msgs/String."""
    return cdr("std_msgs/msg/String", data=text)


def clock_bytes(t_ns: int) -> bytes:
    """A serialized rosgraph_msgs/Clock."""
    return cdr("rosgraph_msgs/msg/Clock", clock=header(t_ns).stamp)


def accel_bytes(t_ns: int, accel_z_m_s2: float, frame: str = "shaker_head") -> bytes:
    """A serialized geometry_msgs/AccelStamped like the rig's base accelerometer."""
    store = typestore()
    vector = store.types["geometry_msgs/msg/Vector3"]
    accel = store.types["geometry_msgs/msg/Accel"](linear=vector(x=0.0, y=0.0, z=accel_z_m_s2),
                                                   angular=vector(x=0.0, y=0.0, z=0.0))
    return cdr("geometry_msgs/msg/AccelStamped", header=header(t_ns, frame), accel=accel)
