# Source this to use the workspace in a shell: the venv plus the colcon install
# (the equivalent of sourcing /opt/ros/jazzy/setup.bash and install/setup.bash).
_tb_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
set +u
# shellcheck disable=SC1091
source "$_tb_root/.venv/bin/activate"
# shellcheck disable=SC1091
source "$_tb_root/ros2_ws/install/setup.bash"
unset _tb_root
