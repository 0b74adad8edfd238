"""``tail_arm_rig``: arm the rig bridge (``/rig/arm``) once its target is connected; exit 0 when armed.

    tail_arm_rig                 # wait up to 60 s for the bridge and its target, then arm
    tail_arm_rig --timeout-s 10

Exit codes: 0 armed, 1 not armed within the time (the reason is the last line), 2 a bad argument.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def main(argv=None) -> int:
    """Entry point (module docstring)."""
    p = argparse.ArgumentParser(prog="tail_arm_rig", description=__doc__.splitlines()[0])
    p.add_argument("--timeout-s", type=float, default=60.0, help="give up after this much wall time (default 60)")
    args, ros_args = p.parse_known_args(sys.argv[1:] if argv is None else argv)
    if not args.timeout_s > 0:
        print(f"tail_arm_rig: error: --timeout-s {args.timeout_s:g} must be > 0", file=sys.stderr)
        return 2
    import rclpy
    from rclpy.node import Node

    from tail_common.process_lifetime import exit_with_parent
    from tail_common.ros.node_main import make_executor

    from ..arming import arm_rig

    exit_with_parent("tail_arm_rig")
    rclpy.init(args=ros_args)
    node = Node("rig_arming")
    executor = make_executor()
    executor.add_node(node)
    try:
        armed = arm_rig(node, executor, args.timeout_s, log=lambda line: node.get_logger().info(line))
    except KeyboardInterrupt:
        armed = False
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0 if armed else 1


if __name__ == "__main__":
    raise SystemExit(main())
