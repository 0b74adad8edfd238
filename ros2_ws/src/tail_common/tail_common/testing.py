"""Test support shared by every package's tests (each ``test/conftest.py`` imports its fixtures from here).

ROS isolation: every test that talks ROS gets its own DDS domain id from
``ros_domain`` (locked against concurrent test runs on the machine) and
discovery is limited to localhost; every node and process a test starts is
destroyed or killed by the test's own context managers. Tests of the
installed executables find them through the ament index of the workspace the
test command built (``installed_executable``).
"""

from __future__ import annotations

import fcntl
import itertools
import os
import pathlib
import tempfile

import pytest

__all__ = ["configure_environment", "ros_domain", "ros_env", "installed_executable", "install_prefix",
           "repository_root", "process_gone"]


def configure_environment() -> None:
    """The environment every test and every process a test starts runs in (call it from conftest.py).

    Discovery on localhost only; Fast DDS over UDP only, no shared-memory
    transport: tests SIGKILL ROS processes on purpose, and a participant
    created later that opens a shared-memory port segment left behind by a
    killed peer can segfault inside Fast DDS (eProsima/Fast-DDS#6501; ROS 2's
    own launch_ros#562 and system_tests#605 disable SHM in tests for the same
    reason). The rig itself (main job, benchmarks) keeps the default transports.
    """
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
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


@pytest.fixture
def ros_env(ros_domain):
    """Environment for a child ROS process: this test's domain, localhost only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(ros_domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def install_prefix(package: str) -> pathlib.Path:
    """The install prefix of ``package`` (through the ament index); fails the test if it is not built."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        return pathlib.Path(get_package_prefix(package))
    except PackageNotFoundError:
        pytest.fail(f"{package} is not installed: run scripts/run_tests.sh (it builds the workspace)")


def installed_executable(package: str, name: str) -> pathlib.Path:
    """Path of an installed executable; fails the test if the workspace is not built."""
    path = install_prefix(package) / "lib" / package / name
    if not path.exists():
        pytest.fail(f"{path} missing: run scripts/run_tests.sh (it builds the workspace)")
    return path


def repository_root() -> pathlib.Path:
    """The repository this source tree belongs to (README.md, scripts/, benchmarks/)."""
    here = pathlib.Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "README.md").is_file() and (parent / "ros2_ws").is_dir():
            return parent
    pytest.fail(f"{here} is not inside the testbed repository")


def process_gone(pid: int) -> bool:
    """True once process ``pid`` has exited (a zombie left for init to reap counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True
