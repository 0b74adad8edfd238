"""tail_controller: one tail's controller node (run one per tail, in its namespace).

Subscribes ``strain`` and publishes ``command`` relative to its namespace
(``/right_tail`` or ``/left_tail``). Each strain sample is answered with a
command stamped with that sample's time -- the rig's lockstep contract. A
sample received again (the plant re-sends an unanswered sample) is answered
with the same command without stepping the law again, so a re-send never
changes the result.
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState
from tail_plant_sim.config import ConfigError
from tail_plant_sim.parameters import TAILS
from tail_plant_sim.ros_io import LOCKSTEP_QOS, ns_from_stamp, run_node
from tail_plant_sim.ros_params import declare_value

from .laws import LAWS

__all__ = ["TailControllerNode", "tail_from_namespace", "main"]


def tail_from_namespace(namespace: str) -> str | None:
    """``'/right_tail'`` -> ``'right'``; None if the namespace names no tail."""
    leaf = namespace.rstrip("/").rsplit("/", 1)[-1]
    for tail in TAILS:
        if leaf == f"{tail}_tail":
            return tail
    return None


class TailControllerNode(Node):
    """Answers each strain sample of its tail with a stamped command."""

    def __init__(self, **kwargs):
        super().__init__("tail_controller", **kwargs)
        tail = declare_value(self, "tail", "", "right or left; empty = from the namespace", read_only=True)
        self.tail = tail or tail_from_namespace(self.get_namespace())
        if self.tail not in TAILS:
            raise ConfigError(
                f"tail = {tail!r} and namespace {self.get_namespace()!r} name no tail; "
                "run in namespace /right_tail or /left_tail, or set tail:=right|left"
            )
        law = declare_value(self, "law", "zero", f"control law, one of: {', '.join(LAWS)}")
        if law not in LAWS:
            raise ConfigError(f"law = {law!r} is unknown; accepted: {', '.join(LAWS)}")
        self.law = LAWS[law]()
        self._command = JointState(name=[f"{self.tail}_tail"])
        self._command.header.frame_id = f"{self.tail}_tail_pzt"
        self._last_stamp_ns = None
        self._pub = self.create_publisher(JointState, "command", LOCKSTEP_QOS)
        self.create_subscription(JointState, "strain", self._on_strain, LOCKSTEP_QOS)

    def _on_strain(self, msg: JointState) -> None:
        stamp_ns = ns_from_stamp(msg.header.stamp)
        if stamp_ns != self._last_stamp_ns:
            voltage = self.law.step(stamp_ns * 1e-9, msg.position[0]) if msg.position else 0.0
            self._command.effort = [voltage]
            self._command.header.stamp = msg.header.stamp
            self._last_stamp_ns = stamp_ns
        self._pub.publish(self._command)


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_controllers tail_controller``."""
    raise SystemExit(run_node("tail_controller", TailControllerNode, args))


if __name__ == "__main__":
    main()
