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

import fcntl
import itertools
import os
import pathlib
import sys
import tempfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
INSTALL = ROOT / "ros2_ws" / "install"
for pkg in ("tail_plant_sim", "tail_controllers", "tail_identification"):
    sys.path.insert(0, str(SRC / pkg))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# Fast DDS over UDP only, no shared-memory transport: tests SIGKILL ROS processes on purpose, and a
# participant created later that opens a shared-memory port segment left behind by a killed peer can
# segfault inside Fast DDS (eProsima/Fast-DDS#6501; ROS 2's own launch_ros#562 and system_tests#605
# disable SHM in tests for the same reason). A CI run lost a pytest worker that way. Every process a test
# starts inherits this; the rig itself (main job, benchmarks) keeps the default transports.
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")

# Domain ids 1..100 are usable on Linux with the default port mapping. A test holds an exclusive
# lock on its id for its whole duration, so test runs in parallel on one machine never share one.
_LOCK_DIR = pathlib.Path(tempfile.gettempdir()) / "tail_testbed_ros_domains"
_start = itertools.count(os.getpid() % 100)


@pytest.fixture
def ros_domain():
    """A DDS domain id for this test alone (locked against concurrent test runs)."""
    _LOCK_DIR.mkdir(exist_ok=True)
    first = next(_start)
    for i in range(100):
        domain = 1 + (first + i) % 100
        handle = open(_LOCK_DIR / f"{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    pytest.fail("no free ROS domain id in 1..100 (all locked by other test runs)")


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
