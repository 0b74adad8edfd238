"""Shared test set-up.

Tests import the packages from their sources (ros2_ws/src/<pkg>) so that a
test always sees the code beside it; tests of the executables use the colcon
install tree that scripts/run_tests.sh builds first.

ROS isolation: every test that talks ROS gets its own DDS domain id from
``ros_domain`` and discovery is limited to localhost (run_tests.sh exports
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); every node and process a test starts
is destroyed or killed by the test's own context managers.
"""

from __future__ import annotations

import itertools
import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
INSTALL = ROOT / "ros2_ws" / "install"
for pkg in ("tail_plant_sim", "tail_controllers", "tail_identification"):
    sys.path.insert(0, str(SRC / pkg))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

# Domain ids 1..100 are usable on Linux with the default port mapping. Runs in
# parallel on one machine start at different offsets (from the process id).
_domains = itertools.count()
_DOMAIN_BASE = os.getpid() % 100


@pytest.fixture
def ros_domain() -> int:
    """A DDS domain id for this test alone."""
    return 1 + (_DOMAIN_BASE + next(_domains)) % 100


def installed_executable(package: str, name: str) -> pathlib.Path:
    """Path of an installed executable; fails the test if the workspace is not built."""
    path = INSTALL / package / "lib" / package / name
    if not path.exists():
        pytest.fail(f"{path} missing: run scripts/run_tests.sh (it builds the workspace)")
    return path


@pytest.fixture
def ros_env(ros_domain):
    """Environment for a child ROS process: this test's domain, localhost only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(ros_domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env
