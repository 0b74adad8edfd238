"""SampleCollector: a node that keeps every rig sample in memory, aligned by stamp.

The live counterpart of the bag reader: it subscribes to both tails' strain
and command topics and the base accelerometer, drops repeats of a stamp (the
plant re-sends unanswered samples) and returns time-aligned numpy arrays.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from geometry_msgs.msg import AccelStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from tail_plant_sim.parameters import TAILS
from tail_plant_sim.ros_io import BASE_ACCEL_TOPIC, LOCKSTEP_QOS, command_topic, ns_from_stamp, strain_topic
from tail_plant_sim.sensors import STANDARD_GRAVITY_M_S2

__all__ = ["RigRecord", "SampleCollector"]


@dataclasses.dataclass
class RigRecord:
    """Time-aligned samples; rows are sample instants t_k (ascending).

    ``voltage_v`` is the command that answered each sample (NaN where none
    arrived, e.g. a missing controller).
    """

    t_ns: np.ndarray
    strain_ue: np.ndarray
    excitation_force_ue_per_s2: np.ndarray
    base_accel_m_s2: np.ndarray
    voltage_v: np.ndarray

    @property
    def t_s(self) -> np.ndarray:
        return self.t_ns * 1e-9

    @property
    def base_accel_g(self) -> np.ndarray:
        """Base acceleration in g (published in m/s^2)."""
        return self.base_accel_m_s2 / STANDARD_GRAVITY_M_S2


class SampleCollector(Node):
    """Collects the rig's samples; see the module docstring."""

    def __init__(self, node_name: str = "sample_collector", **kwargs):
        super().__init__(node_name, **kwargs)
        self._strain = {t: {} for t in TAILS}
        self._command = {t: {} for t in TAILS}
        self._accel: dict[int, float] = {}
        for t in TAILS:
            self.create_subscription(JointState, strain_topic(t), lambda m, t=t: self._on_strain(t, m), LOCKSTEP_QOS)
            self.create_subscription(JointState, command_topic(t), lambda m, t=t: self._on_command(t, m),
                                     LOCKSTEP_QOS)
        self.create_subscription(AccelStamped, BASE_ACCEL_TOPIC, self._on_accel, LOCKSTEP_QOS)
        self.latest_ns = -1

    def _on_strain(self, tail: str, msg: JointState) -> None:
        stamp = ns_from_stamp(msg.header.stamp)
        self._strain[tail].setdefault(stamp, (msg.position[0], msg.effort[0]))
        if stamp > self.latest_ns:
            self.latest_ns = stamp

    def _on_command(self, tail: str, msg: JointState) -> None:
        self._command[tail].setdefault(ns_from_stamp(msg.header.stamp), msg.effort[0])

    def _on_accel(self, msg: AccelStamped) -> None:
        self._accel.setdefault(ns_from_stamp(msg.header.stamp), msg.accel.linear.z)

    def clear(self) -> None:
        """Forget every sample collected so far (the next record starts empty)."""
        for store in (*self._strain.values(), *self._command.values(), self._accel):
            store.clear()
        self.latest_ns = -1

    def record(self) -> RigRecord:
        """Samples seen on every measured channel, aligned by stamp."""
        stamps = sorted(set(self._strain[TAILS[0]]) & set(self._strain[TAILS[1]]) & set(self._accel))
        strain = np.array([[self._strain[t][s][0] for t in TAILS] for s in stamps]).reshape(-1, 2)
        force = np.array([[self._strain[t][s][1] for t in TAILS] for s in stamps]).reshape(-1, 2)
        voltage = np.array([[self._command[t].get(s, np.nan) for t in TAILS] for s in stamps]).reshape(-1, 2)
        return RigRecord(
            t_ns=np.array(stamps, dtype=np.int64),
            strain_ue=strain,
            excitation_force_ue_per_s2=force,
            base_accel_m_s2=np.array([self._accel[s] for s in stamps]),
            voltage_v=voltage,
        )
