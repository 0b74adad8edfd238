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

    ``defaults`` overrides declared defaults (``record.launch.py``: ``record:=true``). The plant's exit
    (:data:`~tail_bringup.launch_arguments.END_OF_RUN_PROCESS`) emits ``Shutdown``: the launch ends with
    the run.
    """
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from .launch_arguments import END_OF_RUN_PROCESS, arguments_from_strings, declared_arguments

    declared = declared_arguments(kind)

    def start(context):
        values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in declared}
        actions = []
        for spec in nodes(arguments_from_strings(kind, values)):
            node = Node(package=spec.package, executable=spec.executable, namespace=spec.namespace, output="screen",
                        parameters=[{**spec.parameters, "use_sim_time": spec.use_sim_time}])
            actions.append(node)
            if spec.name == END_OF_RUN_PROCESS:
                actions.append(RegisterEventHandler(OnProcessExit(
                    target_action=node, on_exit=[EmitEvent(event=Shutdown(reason="the run ended"))])))
        return actions

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=(defaults or {}).get(name, default), description=description)
         for name, default, description in declared] + [OpaqueFunction(function=start)])
