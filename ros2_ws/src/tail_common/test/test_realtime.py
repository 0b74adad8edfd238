"""Real-time accounting with explicit clocks: the sample clock, deadlines, latency histogram, stalls, OS set-up."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tail_common import realtime_os
from tail_common.realtime import HISTOGRAM_EDGES_US, LatencyHistogram, LoopAccount, SampleClock
from tail_common.realtime_os import configure_realtime

US = 1000


def test_histogram_percentiles_bracket_the_exact_ones_within_a_bin():
    rng = np.random.default_rng(0)
    latencies_us = np.concatenate([rng.uniform(150, 450, 9000), rng.uniform(1000, 3000, 900), [47_000.0]])
    h = LatencyHistogram()
    latencies_ns = [int(x * US) for x in latencies_us]
    for x in latencies_ns:
        h.add(x)
    assert h.count == len(latencies_us)
    assert h.max_ns == max(latencies_ns)
    assert h.mean_us == pytest.approx(np.mean(latencies_ns) / US, rel=1e-12)
    edges = np.array(HISTOGRAM_EDGES_US + (10**9,))
    for q in (50.0, 90.0, 99.0, 99.9):
        exact = np.percentile(latencies_us, q, method="inverted_cdf")
        got = h.percentile_us(q)
        i = np.searchsorted(edges, exact, side="right")
        width = edges[i] - edges[i - 1]
        assert exact <= got <= exact + width, q  # the bin's upper edge: never optimistic, at most a bin off
    assert h.percentile_us(100.0) == pytest.approx(47_000.0, abs=1e-3)
    assert sum(n for _, n in h.bins()) == h.count
    assert h.text().split()[-1] == "47000:1"


def test_an_empty_histogram_has_no_percentiles():
    assert np.isnan(LatencyHistogram().percentile_us(50.0)) and np.isnan(LatencyHistogram().mean_us)


class FakeClock:
    def __init__(self, t_ns=1_000_000_000):
        self.t_ns = t_ns

    def __call__(self):
        return self.t_ns


def test_the_sample_clock_is_absolute_a_late_sample_does_not_shift_the_next():
    clock = FakeClock()
    sc = SampleClock(500_000, now_ns=clock)
    sc.start(0)
    assert sc.last_due() == 0 and sc.due_ns(3) == clock.t_ns + 1_500_000
    clock.t_ns += 499_999
    assert sc.last_due() == 0 and sc.seconds_until(1) == pytest.approx(1e-9)
    clock.t_ns += 2_000_001  # a 2 ms stall: samples 1..5 are all due now
    assert sc.last_due() == 5 and sc.due_ns(6) == sc.start_ns + 3_000_000
    with pytest.raises(ValueError):
        SampleClock(0)


def test_loop_account_counts_late_commands_misses_streaks_stalls_and_late_latencies():
    period = 500_000
    acc = LoopAccount(("right", "left"), period)
    t0 = 10_000_000
    # Sample 0: both answer in 300 us. Sample 1: left never answers. Sample 2: right answers after the
    # deadline (its sample closed first). Sample 3: published 1.2 periods late (a stall), both in time.
    acc.published(0, t0, due_ns=t0)
    acc.answered("right", 0, t0 + 300 * US)
    acc.answered("left", 0, t0 + 310 * US)
    assert acc.close(0) == ()
    acc.published(1, t0 + period, due_ns=t0 + period)
    assert acc.answered("right", 1, t0 + period + 200 * US)
    assert acc.answered("right", 1, t0 + period + 250 * US)  # a repeat counts once
    assert acc.close(1) == ("left",)
    acc.published(2, t0 + 2 * period, due_ns=t0 + 2 * period)
    acc.answered("left", 2, t0 + 2 * period + 100 * US)
    assert acc.close(2) == ("right",)
    assert not acc.answered("right", 2, t0 + 2 * period + 900 * US)  # after its deadline: late, counted
    acc.published(3, t0 + 4.2 * period, due_ns=t0 + 3 * period)
    acc.answered("right", 3, t0 + 4.2 * period + 100 * US)
    acc.answered("left", 3, t0 + 4.2 * period + 100 * US)
    assert acc.close(3) == ()
    assert not acc.answered("left", 77, t0)  # never published: nothing counted
    s = acc.summary()
    assert s["rt_samples"] == 4 and s["rt_missed_samples"] == 2 and s["rt_missed_fraction"] == 0.5
    assert s["rt_late_right"] == 1 and s["rt_late_left"] == 1 and s["rt_late_answers"] == 1
    assert s["rt_longest_miss_streak"] == 2
    assert s["rt_longest_stall_us"] == pytest.approx(1.2 * period / US) and s["rt_stalled_samples"] == 1
    # Latencies: 300, 310, 200, 100, 900 (the late one), 100, 100 us.
    assert s["rt_latency_count"] == 7 and s["rt_latency_max_us"] == pytest.approx(900.0)
    assert s["rt_latency_mean_us"] == pytest.approx((300 + 310 + 200 + 100 + 900 + 100 + 100) / 7)


def test_realtime_set_up_reports_what_it_applied_and_a_clear_line_for_what_the_os_refuses(monkeypatch):
    assert configure_realtime(0, False).lines == ()
    with pytest.raises(ValueError):
        configure_realtime(100)

    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(realtime_os, "limit_blas_threads", lambda: 2)  # (tested in a process of its own below)
    report = configure_realtime(50, what="the plant")
    assert report.priority is None and not report.fully_applied
    (blas_level, blas_line), (level, line) = report.lines
    assert blas_level == "info" and blas_line.startswith("the plant: BLAS limited to one thread (2 libraries")
    assert level == "warn" and "the plant: SCHED_FIFO priority 50 refused" in line and "CAP_SYS_NICE" in line


BLAS_CHECK = textwrap.dedent("""
    import json, os
    import numpy
    from threadpoolctl import threadpool_info
    before = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    from tail_common.realtime_os import configure_realtime
    report = configure_realtime(1, what="check")   # (SCHED_FIFO 1 granted or refused: either way)
    import scipy.linalg   # a BLAS library loaded after the set-up
    scipy.linalg.expm(numpy.eye(4))
    after = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    print(json.dumps({"before": before, "after": after, "lines": report.lines}))
""")


def test_a_realtime_process_runs_every_blas_library_on_one_thread_also_those_loaded_later():
    """OpenBLAS pool workers busy-wait; under SCHED_FIFO they starved a controller's expm (realtime_os docstring)."""
    env = {k: v for k, v in os.environ.items() if k not in realtime_os.BLAS_THREAD_VARIABLES}
    out = subprocess.run([sys.executable, "-c", BLAS_CHECK], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["before"] == [os.cpu_count()]  # numpy's pool, one worker per core, before the set-up
    assert len(result["after"]) == 2 and result["after"] == [1, 1]  # numpy's and scipy's, each on its caller
    assert result["lines"][0][1].startswith("check: BLAS limited to one thread (1 libraries loaded)")


def test_the_middlewares_asynchronous_writer_thread_stays_under_the_default_scheduler(monkeypatch):
    """Under SCHED_FIFO it spun when its reader was starved, and took a core (realtime_os docstring)."""
    import ctypes
    import threading

    names, ready, done = {}, threading.Barrier(3), threading.Event()

    def thread(name):
        ctypes.CDLL(None).prctl(15, name.encode(), 0, 0, 0)  # (PR_SET_NAME, as Fast DDS names its threads)
        names[name] = threading.get_native_id()
        ready.wait()
        done.wait()

    workers = [threading.Thread(target=thread, args=(n,)) for n in ("dds.asyn.0.0", "dds.shm.7411")]
    for w in workers:
        w.start()
    scheduled = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda tid, policy, param: scheduled.append((tid, policy)))
    monkeypatch.setattr(realtime_os, "limit_blas_threads", lambda: 0)
    try:
        ready.wait()
        report = configure_realtime(1, what="check")
    finally:
        done.set()
        for w in workers:
            w.join()
    fifo = {tid for tid, policy in scheduled if policy == os.SCHED_FIFO}
    assert names["dds.asyn.0.0"] not in fifo and len(scheduled) == len(fifo)
    assert names["dds.shm.7411"] in fifo and threading.get_native_id() in fifo  # (the receive thread, the caller)
    assert "(dds.asyn.0.0 kept under the default scheduler)" in report.lines[1][1]
