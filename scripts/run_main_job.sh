#!/usr/bin/env bash
# The main job: set up (idempotent), then run the parametric-resonance experiment
# on the simulated rig through the node graph. Arguments go to main_job (see --help).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
cd "$ROOT"
exec "$ROOT/ros2_ws/install/tail_bringup/lib/tail_bringup/main_job" "$@"
