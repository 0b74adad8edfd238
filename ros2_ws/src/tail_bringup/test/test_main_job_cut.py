"""The main job cuts each run where its response has settled: a function of the samples, not of the load."""

import numpy as np

from tail_bringup.main_job import STEADY_WINDOW_S, SettledEnd, _before
from tail_common.run_record import RunRecord

RATE_HZ = 2000.0


def _record(duration_s, amplitude):
    t_ns = np.arange(int(duration_s * RATE_HZ), dtype=np.int64) * 500_000
    t = t_ns * 1e-9
    strain = np.column_stack([amplitude(t) * np.cos(2 * np.pi * 9.0 * t)] * 2)
    n = len(t)
    return RunRecord(t_ns, strain, np.zeros((n, 2)), np.zeros(n), np.zeros((n, 2)))


def _settling(t):
    return 100.0 * (1.0 - np.exp(-t / 1.2))  # the amplitude changes by < 0.5 % per window after about 8 s


def test_the_cut_is_the_first_settled_window_whatever_the_live_collector_saw():
    # The live stop comes later on a loaded machine (here at 12.3 or 19.7 s of rig time): same cut.
    ends = [SettledEnd(9.0, 3.0).update(_record(d, _settling)) for d in (12.3, 19.7)]
    assert ends[0] == ends[1] and ends[0] % STEADY_WINDOW_S == 0.0
    # It is the first grid point that settled: the one before it did not.
    live = SettledEnd(9.0, 3.0)
    assert live.update(_record(ends[0] - 0.1, _settling)) is None and live.next_s == ends[0]
    assert live.update(_record(ends[0] + 0.4, _settling)) == ends[0]
    cut = _before(_record(19.7, _settling), ends[0])
    assert len(cut.t_ns) == int(ends[0] * RATE_HZ) and cut.t_ns[-1] < ends[0] * 1e9


def test_no_cut_before_the_minimum_duration_and_none_while_the_response_grows():
    assert SettledEnd(9.0, 10.0).update(_record(14.0, lambda t: 50.0 + 0.0 * t)) == 10.0  # settled at once
    assert SettledEnd(9.0, 3.0).update(_record(20.0, lambda t: 1.0 + 5.0 * t)) is None  # never settles
