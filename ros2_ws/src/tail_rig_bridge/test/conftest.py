"""pytest set-up of tail_rig_bridge's tests: the shared ROS isolation (tail_common.testing)."""

from tail_common.testing import configure_environment, ros_domain, ros_env  # noqa: F401 (fixtures)

configure_environment()
