"""The simulated rig: plant, excitation generator and a controller per tail (a recorder with ``record:=true``).

    ros2 launch tail_bringup rig.launch.py                       # 10 s of the main job's experiment, open loop
    ros2 launch tail_bringup rig.launch.py right_law:=cubic_velocity left_law:=cubic_velocity amplitude_g:=3.2
    ros2 launch tail_bringup rig.launch.py program_file:=sweep.yaml duration_s:=120.0 record:=true
    ros2 launch tail_bringup rig.launch.py --show-args           # every argument, its default and meaning

The arguments, the nodes and the end of the launch (the plant's exit) are
:mod:`tail_bringup.launch_arguments`; ``ProcessGraph`` starts the same processes.
"""

from tail_bringup.launch_actions import launch_description
from tail_bringup.launch_arguments import RigLaunchArguments, launch_nodes


def generate_launch_description():
    return launch_description(RigLaunchArguments, launch_nodes)
