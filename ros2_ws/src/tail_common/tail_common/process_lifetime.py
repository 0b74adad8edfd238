"""A rig process started by a tool ends when that tool ends (ROS-free, Linux).

The bring-up's tools (:class:`tail_bringup.graph.ProcessGraph`, the recorded runs, the benchmarks)
start every node as a process of its own, in its own session (so that a Ctrl-C in the terminal
reaches the tool, which then stops its processes in order). A tool that is killed instead -- SIGKILL,
``timeout``'s SIGTERM, a crashed CI job -- never runs that stop, and its processes went on: found on
this rig as orphaned plants and controllers (one pair spinning under SCHED_FIFO) still running, and
still on the tool's ROS domain, minutes later.

The standard remedy on Linux is the parent-death signal (``prctl(PR_SET_PDEATHSIG)``): the tool puts
its process id into each child's environment (:func:`child_environment`, :data:`PARENT_PID_ENV`),
and the child, first thing in its ``main`` (:func:`exit_with_parent`), asks the kernel for SIGINT
when that parent goes -- SIGINT, the signal of every node's orderly stop (a recorder closes its bag).
A child whose parent is already gone by then exits at once. A process started by hand, by ``ros2
run`` or by ``ros2 launch`` has no such variable and is not affected (launch stops its own processes).

Choice: the signal follows the *thread* that started the child (the kernel's rule); the tools start
their graphs from the thread that also stops them.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
from typing import Mapping

__all__ = ["PARENT_PID_ENV", "child_environment", "exit_with_parent"]

#: Environment variable naming the process whose end ends this one.
PARENT_PID_ENV = "TAIL_PARENT_PID"

PR_SET_PDEATHSIG = 1


def child_environment(env: Mapping[str, str]) -> dict[str, str]:
    """``env`` for a child process that must end with this process."""
    return {**env, PARENT_PID_ENV: str(os.getpid())}


def exit_with_parent(name: str, env: Mapping[str, str] | None = None) -> None:
    """When started by a tool (:data:`PARENT_PID_ENV` set), get SIGINT when it ends; exit if it has already.

    ``name`` names the process in the line printed when it exits at once. A value that is not a
    process id is a configuration error of the caller: one line, exit code 2.
    """
    value = (os.environ if env is None else env).get(PARENT_PID_ENV)
    if not value:
        return
    try:
        parent = int(value)
    except ValueError:
        print(f"[{name}] error: {PARENT_PID_ENV} = {value!r} is not a process id; unset it", file=sys.stderr)
        raise SystemExit(2) from None
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGINT), 0, 0, 0) != 0:
        print(f"[{name}] warning: cannot ask for a signal when the starting process {parent} ends "
              f"({os.strerror(ctypes.get_errno())}): stop this process yourself if that one is killed",
              file=sys.stderr)
        return
    if os.getppid() != parent:  # (it ended before the request above: no signal will come)
        print(f"[{name}] the process that started this one ({parent}) has ended: exiting", file=sys.stderr)
        raise SystemExit(0)
