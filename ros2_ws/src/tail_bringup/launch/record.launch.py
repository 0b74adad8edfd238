"""The simulated rig recorded into a bag: ``rig.launch.py`` with ``record:=true``.

    ros2 launch tail_bringup record.launch.py bag:=bags/run1     # 10 s of the main job's experiment, recorded
    ros2 launch tail_bringup record.launch.py --show-args

The recorder starts first and the plant waits for its subscriptions, so the bag holds every sample.
"""

from tail_bringup.launch_actions import launch_description
from tail_bringup.launch_arguments import RigLaunchArguments, launch_nodes


def generate_launch_description():
    return launch_description(RigLaunchArguments, launch_nodes, defaults={"record": "true"})
