"""Standard real-time process set-up on Linux (ROS-free): SCHED_FIFO priority, locked memory, CPU affinity.

What a process of a real-time loop asks of the OS (the practice of ROS 2's real-time guides and
``cyclictest``): every thread under ``SCHED_FIFO`` at a fixed priority, so that the loop preempts
every ordinary process on the machine and is preempted only by higher real-time work; all its
memory locked (``mlockall(MCL_CURRENT | MCL_FUTURE)``), so that no page fault stalls a sample;
optionally pinned to a set of CPUs.

:func:`configure_realtime` applies what the OS allows and returns one line per request saying
what happened -- applied, or refused with the reason and the fix (``CAP_SYS_NICE`` /
``ulimit -r`` for the priority, ``CAP_IPC_LOCK`` / ``ulimit -l`` for the memory) -- which the
caller logs. Nothing raises: a machine that refuses real-time scheduling still runs the loop,
and says so. The priority is applied to every thread that exists (``/proc/self/task``) but one (below): the
middleware's receive and event threads were created when the node's participant was, and the
threads created later inherit the policy of the thread that creates them.

BLAS thread pools: numpy's and scipy's OpenBLAS each start worker threads (one per core) that
busy-wait for work. Under SCHED_FIFO such a worker never yields to its caller's thread of the same
priority on the same core: a controller computing its velocity filter's ``expm`` at start-up was
found spinning both cores for minutes (and deaf to SIGTERM). A real-time process therefore limits
every BLAS library to one thread -- the caller's -- before it raises its priority
(:func:`limit_blas_threads`; the rig's matrices are a few rows, a pool only costs). Libraries loaded
later start with one thread too (``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``).

The middleware's asynchronous writer thread stays under the default scheduler (:data:`TIME_SHARING_THREADS`).
Fast DDS gives each participant one (``dds.asyn.<participant>.<n>``); with the rig's synchronous
publication (:mod:`tail_common.ros.transport`) it sends no sample, only a reliable writer's repairs and
late joiners' history. When a reader is starved (a recorder under the default scheduler) it retries in
a loop; under SCHED_FIFO that loop never yields to the reader it waits for. Found here: the bridge's and
a controller's ``dds.asyn.0.0`` at 90 % each, both cores taken, the recorder and the job starved for
minutes (the main job through the emulated target; Fast-DDS issue 5272 reports the same thread at
92 % in a SCHED_FIFO process).

Linux's real-time throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) keeps
a runaway FIFO thread from locking up the machine; the rig's loops sleep between samples.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import os

__all__ = ["RealtimeReport", "configure_realtime", "limit_blas_threads", "BLAS_THREAD_VARIABLES", "MCL_CURRENT",
           "MCL_FUTURE", "TIME_SHARING_THREADS"]

MCL_CURRENT = 1
MCL_FUTURE = 2

#: Environment variables that set the thread count of a BLAS library when it is loaded.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclasses.dataclass(frozen=True)
class RealtimeReport:
    """What :func:`configure_realtime` got: ``priority`` None when not under SCHED_FIFO; one line per request."""

    priority: int | None
    memory_locked: bool
    cpus: tuple[int, ...] | None
    lines: tuple[tuple[str, str], ...]  # (level "info" | "warn", message)

    @property
    def fully_applied(self) -> bool:
        """True when nothing asked for was refused."""
        return all(level == "info" for level, _ in self.lines)


#: Thread names (prefixes) left under the default scheduler by :func:`configure_realtime` (module docstring).
TIME_SHARING_THREADS = ("dds.asyn.",)


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def _thread_name(tid: int) -> str:
    try:
        with open(f"/proc/self/task/{tid}/comm") as f:
            return f.read().strip()
    except OSError:
        return ""


def limit_blas_threads() -> int:
    """One thread for every BLAS library loaded now and loaded later; returns how many are loaded now."""
    from threadpoolctl import threadpool_info, threadpool_limits

    for name in BLAS_THREAD_VARIABLES:
        os.environ[name] = "1"
    threadpool_limits(limits=1, user_api="blas")
    return sum(1 for pool in threadpool_info() if pool.get("user_api") == "blas")


def configure_realtime(priority: int = 0, lock_memory: bool = False, cpus: tuple[int, ...] | None = None,
                       what: str = "this process") -> RealtimeReport:
    """Apply SCHED_FIFO at ``priority`` (1-99; 0 = leave the scheduling alone), mlockall, CPU affinity.

    Returns a :class:`RealtimeReport`; ``what`` names the process in its lines.
    """
    lines: list[tuple[str, str]] = []
    applied_priority = None
    if priority:
        if not 1 <= priority <= 99:
            raise ValueError(f"real-time priority {priority} out of range; accepted: 1..99 (0 = off)")
        libraries = limit_blas_threads()
        lines.append(("info", f"{what}: BLAS limited to one thread ({libraries} libraries loaded): pool workers "
                              "busy-wait, and under SCHED_FIFO they starve the loop"))
        refused, time_sharing = [], []
        threads = _threads()
        for tid in threads:
            name = _thread_name(tid)
            if name.startswith(TIME_SHARING_THREADS):
                time_sharing.append(name)
                continue
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            except (OSError, AttributeError) as err:
                refused.append(err)
        if refused:
            lines.append(("warn", f"{what}: SCHED_FIFO priority {priority} refused by the OS ({refused[0]}); running "
                                  "under the default time-sharing scheduler, so other load on the machine delays "
                                  "samples (grant CAP_SYS_NICE or raise 'ulimit -r')"))
        else:
            applied_priority = priority
            kept = f" ({', '.join(time_sharing)} kept under the default scheduler)" if time_sharing else ""
            lines.append(("info", f"{what}: SCHED_FIFO priority {priority} on {len(threads) - len(time_sharing)} "
                                  f"of {len(threads)} threads{kept}"))
    locked = False
    if lock_memory:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            locked = True
            lines.append(("info", f"{what}: memory locked (mlockall current and future)"))
        else:
            err = os.strerror(ctypes.get_errno())
            lines.append(("warn", f"{what}: memory not locked: mlockall refused ({err}); a page fault can stall a "
                                  "sample (grant CAP_IPC_LOCK or raise 'ulimit -l')"))
    applied_cpus = None
    if cpus:
        try:
            for tid in _threads():
                os.sched_setaffinity(tid, set(cpus))
            applied_cpus = tuple(sorted(os.sched_getaffinity(0)))
            lines.append(("info", f"{what}: pinned to CPU(s) {', '.join(map(str, applied_cpus))}"))
        except (OSError, ValueError) as err:
            lines.append(("warn", f"{what}: CPU affinity {sorted(cpus)} refused ({err}); running on any CPU"))
    return RealtimeReport(applied_priority, locked, applied_cpus, tuple(lines))
