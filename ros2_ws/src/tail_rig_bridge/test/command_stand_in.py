"""A stand-in for a tail's controller process: answers every sample of its tail with a constant voltage.

``python command_stand_in.py TAIL VOLTS SESSION_ID`` (ROS arguments of the test's domain from the
environment). It answers each strain sample on the tail's topic with ``VOLTS`` stamped with that sample,
in the session's frame -- what a controller sends -- so that a test can kill it as a controller process
and see, at the wire, what the bridge does with that tail. Not a law: a constant is told apart at the wire
from the bridge's own ramp to 0 V.
"""

import sys

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState

from tail_common.cdr import JointStateEncoder, decode_stamped_joint_state
from tail_common.ros.qos import LOCKSTEP_QOS
from tail_common.session import tag_frame
from tail_common.topics import command_topic, strain_topic


def main() -> None:
    """Answer until killed."""
    tail, volts, session_id = sys.argv[1], float(sys.argv[2]), sys.argv[3]
    rclpy.init()
    node = Node(f"{tail}_command_stand_in")
    encoder = JointStateEncoder(tag_frame(f"{tail}_tail_pzt", session_id), f"{tail}_tail", position=False)
    pub = node.create_publisher(JointState, command_topic(tail), LOCKSTEP_QOS)

    def answer(data: bytes) -> None:
        stamp_ns = decode_stamped_joint_state(data)[0]
        pub.publish(encoder.encode(stamp_ns, effort=volts))

    node.create_subscription(JointState, strain_topic(tail), answer, LOCKSTEP_QOS, raw=True)
    print("answering", file=sys.stderr, flush=True)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
