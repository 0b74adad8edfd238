"""The machine's own real-time floor: how late a SCHED_FIFO thread wakes from an absolute sleep (cyclictest's way).

A periodic loop sleeps to each instant with ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` and
records how late it woke; nothing else runs in it. The rig's real-time loop cannot be more punctual than
this, so its late-command figures (``benchmarks/lockstep_rtf.py --realtime-seconds``) are read beside it.

    source scripts/env.sh && python benchmarks/os_wakeup_latency.py [--period-us 500] [--samples 20000]
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import os
import time

import numpy as np

from tail_common.realtime_os import configure_realtime


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--period-us", type=int, default=500, help="loop period (default 500 us: 2 kHz)")
    p.add_argument("--samples", type=int, default=20000, help="wake-ups measured (default 20000)")
    p.add_argument("--priority", type=int, default=50, help="SCHED_FIFO priority (0: the default scheduler)")
    args = p.parse_args()
    for _, line in configure_realtime(args.priority, lock_memory=True, what="os_wakeup_latency").lines:
        print(line)
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    period = args.period_us * 1000
    late = np.empty(args.samples)
    t = time.monotonic_ns() + period
    for i in range(args.samples):
        ts = _Timespec(*divmod(t, 1_000_000_000))
        libc.clock_nanosleep(1, 1, ctypes.byref(ts), None)  # CLOCK_MONOTONIC, TIMER_ABSTIME
        late[i] = (time.monotonic_ns() - t) / 1000.0
        t += period
    p50, p99, p999 = np.percentile(late, [50, 99, 99.9])
    print(f"load: {os.getloadavg()[0]:.2f}; period {args.period_us} us, {args.samples} wake-ups: late p50 {p50:.0f}, "
          f"p99 {p99:.0f}, p99.9 {p999:.0f}, max {late.max():.0f} us; more than half a period late: "
          f"{100 * np.mean(late > period / 2000):.3f} %")


if __name__ == "__main__":
    main()
