"""One identification experiment of the plan, recorded: then ``identify_parameters`` on the three bags.

    ros2 launch tail_bringup identification.launch.py experiment:=clamped_right
    ros2 launch tail_bringup identification.launch.py experiment:=clamped_left
    ros2 launch tail_bringup identification.launch.py experiment:=coupled
    ros2 run tail_identification identify_parameters bags/identification_*

The experiments are :func:`tail_identification.plan.identification_plan`'s (what the main job runs);
the processes are :func:`tail_bringup.launch_arguments.identification_launch_nodes`.
"""

from tail_bringup.launch_actions import launch_description
from tail_bringup.launch_arguments import IdentificationLaunchArguments, identification_launch_nodes


def generate_launch_description():
    return launch_description(IdentificationLaunchArguments, identification_launch_nodes)
