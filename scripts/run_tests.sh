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
# Two workers (CI has 2 cores), whole files per worker so module-scoped fixtures (recorded bags,
# sweeps) are built once; TEST_WORKERS=0 runs serially in this process.
exec python -m pytest -n "${TEST_WORKERS:-2}" --dist loadfile "$@"
