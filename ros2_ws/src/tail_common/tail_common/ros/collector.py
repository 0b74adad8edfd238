"""SampleCollector: a node that keeps every rig sample in memory, aligned by stamp.

The live counterpart of the bag reader: it subscribes to both tails' strain
and command topics and the base accelerometer, drops repeats of a stamp (the
plant re-sends unanswered samples) and returns time-aligned numpy arrays.
With ``session_id`` it keeps only the messages of that rig session (another
graph on the domain publishes on the same topics).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import AccelStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..parameters import TAILS
from ..run_record import RunRecord
from ..session import frame_session
from ..topics import BASE_ACCEL_TOPIC, command_topic, strain_topic
from .qos import LOCKSTEP_QOS
from .stamps import ns_from_stamp

__all__ = ["SampleCollector"]


class SampleCollector(Node):
    """Collects the rig's samples; see the module docstring."""

    def __init__(self, node_name: str = "sample_collector", session_id: str | None = None, **kwargs):
        super().__init__(node_name, **kwargs)
        self.session_id = session_id
        self._strain = {t: {} for t in TAILS}
        self._command = {t: {} for t in TAILS}
        self._accel: dict[int, float] = {}
        for t in TAILS:
            self.create_subscription(JointState, strain_topic(t), lambda m, t=t: self._on_strain(t, m), LOCKSTEP_QOS)
            self.create_subscription(JointState, command_topic(t), lambda m, t=t: self._on_command(t, m),
                                     LOCKSTEP_QOS)
        self.create_subscription(AccelStamped, BASE_ACCEL_TOPIC, self._on_accel, LOCKSTEP_QOS)
        self.latest_ns = -1

    def _foreign(self, msg) -> bool:
        return self.session_id is not None and frame_session(msg.header.frame_id) != self.session_id

    def _on_strain(self, tail: str, msg: JointState) -> None:
        if self._foreign(msg):
            return
        stamp = ns_from_stamp(msg.header.stamp)
        self._strain[tail].setdefault(stamp, (msg.position[0], msg.effort[0]))
        if stamp > self.latest_ns:
            self.latest_ns = stamp

    def _on_command(self, tail: str, msg: JointState) -> None:
        if self._foreign(msg):
            return
        self._command[tail].setdefault(ns_from_stamp(msg.header.stamp), msg.effort[0])

    def _on_accel(self, msg: AccelStamped) -> None:
        if self._foreign(msg):
            return
        self._accel.setdefault(ns_from_stamp(msg.header.stamp), msg.accel.linear.z)

    def clear(self) -> None:
        """Forget every sample collected so far (the next record starts empty)."""
        for store in (*self._strain.values(), *self._command.values(), self._accel):
            store.clear()
        self.latest_ns = -1

    def record(self) -> RunRecord:
        """Samples seen on every measured channel, aligned by stamp."""
        stamps = sorted(set(self._strain[TAILS[0]]) & set(self._strain[TAILS[1]]) & set(self._accel))
        strain = np.array([[self._strain[t][s][0] for t in TAILS] for s in stamps]).reshape(-1, 2)
        force = np.array([[self._strain[t][s][1] for t in TAILS] for s in stamps]).reshape(-1, 2)
        voltage = np.array([[self._command[t].get(s, np.nan) for t in TAILS] for s in stamps]).reshape(-1, 2)
        return RunRecord(
            t_ns=np.array(stamps, dtype=np.int64),
            strain_ue=strain,
            excitation_force_ue_per_s2=force,
            base_accel_m_s2=np.array([self._accel[s] for s in stamps]),
            voltage_v=voltage,
        )
