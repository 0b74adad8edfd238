"""A stand-in controller process for tests: answers every strain sample of one tail with a fixed voltage.

Usage: constant_controller.py <tail> <voltage_v>
"""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)


def main() -> None:
    tail, voltage = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = Node(f"{tail}_constant_controller")
    pub = node.create_publisher(JointState, f"/{tail}_tail/command", QOS)
    node.create_subscription(
        JointState, f"/{tail}_tail/strain",
        lambda m: pub.publish(JointState(header=m.header, name=m.name, effort=[voltage])), QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
