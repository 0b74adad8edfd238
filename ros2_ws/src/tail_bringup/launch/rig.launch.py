"""Bring up the simulated rig on a full ROS 2 Jazzy install.

    ros2 launch tail_bringup rig.launch.py program_file:=/path/program.yaml [duration_s:=60.0]

Starts the same processes, with the same parameters, as
``tail_bringup.graph.ProcessGraph`` (both use ``graph.node_specs``):
one ``tail_controller`` per tail in /right_tail and /left_tail, the
``excitation_generator`` and the ``plant_simulator`` (the clock). ros2launch is
not installable from PyPI, so this file is exercised only on a full ROS
install; the process list it builds is tested through ``node_specs``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from tail_bringup.graph import node_specs
from tail_bringup.graph_spec import GraphSpec


def _nodes(context):
    program_file = LaunchConfiguration("program_file").perform(context)
    duration_s = float(LaunchConfiguration("duration_s").perform(context))
    law = LaunchConfiguration("law").perform(context)
    specs = node_specs(GraphSpec.from_parameters({"duration_s": duration_s}, {"program_file": program_file},
                                                 {"right": {"law": law}, "left": {"law": law}}).with_session())
    return [
        Node(package=s.package, executable=s.executable, namespace=s.namespace, output="screen",
             parameters=[{**s.parameters, "use_sim_time": s.use_sim_time}])
        for s in specs
    ]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("program_file", description="excitation program YAML"),
        DeclareLaunchArgument("duration_s", default_value="0.0", description="rig time to run; 0 = until stopped"),
        DeclareLaunchArgument("law", default_value="zero", description="control law of both tails' controllers"),
        OpaqueFunction(function=_nodes),
    ])
