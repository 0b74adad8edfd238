#!/usr/bin/env bash
# The test command: set up (idempotent), then run the whole suite.
# ROS tests isolate themselves (own domain ids, localhost-only discovery).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export PYTHONDONTWRITEBYTECODE=1
cd "$ROOT"
exec python -m pytest tests "$@"
