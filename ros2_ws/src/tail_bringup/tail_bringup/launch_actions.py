"""The launch files' one body: declare the arguments, start the nodes, end with the plant (needs ros2launch).

Imported only by ``launch/*.launch.py`` (``launch`` and ``launch_ros`` come with a full ROS install, not
from PyPI); what it starts and when it ends is decided by :mod:`tail_bringup.launch_arguments`, which the
tests check without them.
"""

from __future__ import annotations

from typing import Callable

__all__ = ["launch_description"]


def launch_description(kind: type, nodes: Callable, defaults: dict[str, str] | None = None):
    """A ``LaunchDescription`` declaring ``kind``'s fields as arguments and starting ``nodes(arguments)``.

    ``defaults`` overrides declared defaults (``record.launch.py``: ``record:=true``). The exit of the plant
    or, with ``rig:=emulator|udp``, of the bridge (:func:`~tail_bringup.launch_arguments.end_of_run_process`)
    emits ``Shutdown``: the launch ends with
    the run. With a ``keystore`` argument each node runs in its enclave (:func:`launch_security`).
    """
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from launch.actions import ExecuteProcess

    from .launch_arguments import (arguments_from_strings, declared_arguments, end_of_run_process, launch_node_options,
                                   launch_security)

    declared = declared_arguments(kind)

    def start(context):
        values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in declared}
        arguments = arguments_from_strings(kind, values)
        specs = nodes(arguments)
        security = launch_security(arguments, specs)  # (each node in its enclave; None: security off)
        actions = []
        end_of_run = end_of_run_process(arguments)
        for spec in specs:
            node = (ExecuteProcess(output="screen", **launch_node_options(spec)) if spec.plain
                    else Node(output="screen", **launch_node_options(spec, security)))
            actions.append(node)
            if spec.name == end_of_run:
                actions.append(RegisterEventHandler(OnProcessExit(
                    target_action=node, on_exit=[EmitEvent(event=Shutdown(reason="the run ended"))])))
        return actions

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=(defaults or {}).get(name, default), description=description)
         for name, default, description in declared] + [OpaqueFunction(function=start)])
