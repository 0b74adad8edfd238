#!/usr/bin/env bash
# Set up everything on a fresh machine, idempotently:
#  1. a Python 3.11 virtual environment in .venv with the pinned dependencies
#     (requirements.txt + constraints.txt; reinstalled when either changes),
#  2. the colcon build of ros2_ws (install/ holds the executables and ament index).
# Output of both goes to .venv/setup.log and ros2_ws/log/; a failure prints its tail.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"

find_python() {
  local c
  for c in ${PYTHON:-} python3.11 python3.12 python3; do
    if command -v "$c" >/dev/null 2>&1 &&
       "$c" -c 'import sys; sys.exit(0 if sys.version_info[:2] in ((3, 11), (3, 12)) else 1)' 2>/dev/null; then
      echo "$c"; return 0
    fi
  done
  return 1
}

# One set-up at a time on this checkout (parallel test runs would otherwise build over each other).
if command -v flock >/dev/null 2>&1 && [ -z "${TAIL_SETUP_LOCKED:-}" ]; then
  exec env TAIL_SETUP_LOCKED=1 flock "$ROOT/.setup.lock" bash "$0" "$@"
fi

PY="$(find_python)" || { echo "setup: need Python 3.11 (or 3.12) for the ROS 2 Jazzy wheels; install python3.11" >&2; exit 2; }
STAMP="$(cat "$ROOT/requirements.txt" "$ROOT/constraints.txt" | sha256sum | cut -d' ' -f1)-$("$PY" -V 2>&1)"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$VENV/.requirements-stamp" 2>/dev/null)" != "$STAMP" ]; then
  echo "setup: installing pinned dependencies into .venv (first run takes about a minute)"
  rm -rf "$VENV"
  "$PY" -m venv "$VENV"
  if ! "$VENV/bin/python" -m pip install --disable-pip-version-check -q \
        -r "$ROOT/requirements.txt" -c "$ROOT/constraints.txt" >"$ROOT/.venv/setup.log" 2>&1; then
    tail -n 30 "$ROOT/.venv/setup.log" >&2
    echo "setup: pip install failed (log: .venv/setup.log)" >&2
    exit 1
  fi
  echo "$STAMP" >"$VENV/.requirements-stamp"
fi

cd "$ROOT/ros2_ws"
set +u
# shellcheck disable=SC1091
source "$VENV/bin/activate"
set -u
if ! colcon --log-base log build --symlink-install --base-paths src --event-handlers console_direct- >"$ROOT/.venv/build.log" 2>&1; then
  tail -n 40 "$ROOT/.venv/build.log" >&2
  echo "setup: colcon build failed (log: .venv/build.log)" >&2
  exit 1
fi
