"""The process's ROS arguments as rcl reads them (ROS-free): the one walk over ``--ros-args``.

rcl takes its own arguments from the sections of the command line between a
``--ros-args`` and the next ``--`` (or the end); anything else is the
program's. The node mains check some of those arguments before rclpy reads
them (``--params-file``: :func:`tail_common.ros.node_main.check_parameter_files`;
``--enclave``: :func:`tail_common.security.check_process_security`).
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["ros_argument_values"]


def ros_argument_values(argv: Iterable[str] | None, flags: tuple[str, ...]) -> list[tuple[str, str | None]]:
    """``(flag, value)`` for every one of ``flags`` inside a ``--ros-args`` section, in order.

    The value is the next argument, or None when the flag is the last argument
    (rcl refuses that; the caller names the problem).
    """
    argv = list(argv or [])
    found = []
    in_ros = False
    for i, arg in enumerate(argv):
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in flags:
            found.append((arg, argv[i + 1] if i + 1 < len(argv) else None))
    return found
