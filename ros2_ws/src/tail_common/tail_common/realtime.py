"""Real-time loop accounting, ROS-free: the sample clock, command deadlines and the latency histogram.

What a real-time rig loop must show, sample by sample, whether it is the simulated plant in
``mode:=realtime`` or a bridge to a real-time target (whose hardware clock replaces
:class:`SampleClock`):

* :class:`SampleClock` -- sample k is due at ``start + k * period`` on a monotonic clock (never
  re-based on when the previous sample happened to be served, so a late sample does not shift
  the ones after it); it tells how many samples are due now and how late the one being served is.
* :class:`LoopAccount` -- for every sample k: when it went out (``published``), when each
  channel's command answering it came in (``answered``), and at its deadline (``close``, when the
  loop needs the commands: the next sample instant in a sample-and-hold loop) which channels had
  not answered: those are *late*, and the loop held their previous command. It keeps the latency
  histogram (sample published -> command received, every answer, in time or not), the deadline
  misses (samples with at least one late command), the longest run of consecutive missed
  samples, and the longest *stall*: the largest delay between a sample's due time and its
  publication (the loop itself falling behind its clock).
* :class:`LatencyHistogram` -- fixed bins (10 us to 1 ms, 100 us to 10 ms, 1 ms to 100 ms, one
  overflow bin), percentiles read off it conservatively (a bin's upper edge), exact mean and max.

Times are integer nanoseconds of one monotonic clock (``time.monotonic_ns`` unless a test gives
another); nothing here reads a clock except :class:`SampleClock` through the function it is given.
"""

from __future__ import annotations

import bisect
import time
from typing import Callable, Iterable

__all__ = ["LatencyHistogram", "SampleClock", "LoopAccount", "HISTOGRAM_EDGES_US", "PERCENTILES"]


def _edges_us() -> tuple[int, ...]:
    return tuple(range(0, 1000, 10)) + tuple(range(1000, 10000, 100)) + tuple(range(10000, 100001, 1000))


#: Lower bin edges (us); the last bin is everything >= 100 ms.
HISTOGRAM_EDGES_US = _edges_us()
#: Percentiles every summary reports.
PERCENTILES = (50.0, 90.0, 99.0, 99.9)


class LatencyHistogram:
    """Counts of latencies in :data:`HISTOGRAM_EDGES_US` bins, with the exact count, mean and max."""

    def __init__(self):
        self.counts = [0] * len(HISTOGRAM_EDGES_US)
        self.count = 0
        self.total_ns = 0
        self.max_ns = 0

    def add(self, latency_ns: int) -> None:
        """Count one latency (negative values, a clock's jitter, count as 0)."""
        latency_ns = max(int(latency_ns), 0)
        self.counts[bisect.bisect_right(HISTOGRAM_EDGES_US, latency_ns // 1000) - 1] += 1
        self.count += 1
        self.total_ns += latency_ns
        self.max_ns = max(self.max_ns, latency_ns)

    def percentile_us(self, q: float) -> float:
        """Upper edge (us) of the bin holding the q-th percentile (the exact max for the last); NaN if empty."""
        if not self.count:
            return float("nan")
        rank = q / 100.0 * self.count
        seen = 0
        for i, n in enumerate(self.counts):
            seen += n
            if n and seen >= rank:
                upper = HISTOGRAM_EDGES_US[i + 1] if i + 1 < len(HISTOGRAM_EDGES_US) else None
                return min(upper, self.max_ns / 1000.0) if upper is not None else self.max_ns / 1000.0
        return self.max_ns / 1000.0

    @property
    def mean_us(self) -> float:
        """Mean latency (us); NaN if empty."""
        return self.total_ns / self.count / 1000.0 if self.count else float("nan")

    def bins(self) -> list[tuple[int, int]]:
        """``(lower edge us, count)`` of every non-empty bin."""
        return [(HISTOGRAM_EDGES_US[i], n) for i, n in enumerate(self.counts) if n]

    def text(self) -> str:
        """The non-empty bins as ``lower_us:count`` pairs (what /diagnostics carries)."""
        return " ".join(f"{lo}:{n}" for lo, n in self.bins())


class SampleClock:
    """Sample k is due at ``start_ns + k * period_ns`` (monotonic ns); see the module docstring.

    Parameters
    ----------
    period_ns : sample period (ns)
    now_ns : the clock (default ``time.monotonic_ns``); tests give an explicit one
    """

    def __init__(self, period_ns: int, now_ns: Callable[[], int] = time.monotonic_ns):
        if period_ns <= 0:
            raise ValueError(f"sample period {period_ns} ns must be > 0")
        self.period_ns = int(period_ns)
        self.now_ns = now_ns
        self.start_ns: int | None = None

    def start(self, k: int = 0) -> None:
        """Sample ``k`` is due now."""
        self.start_ns = self.now_ns() - k * self.period_ns

    def due_ns(self, k: int) -> int:
        """When sample ``k`` is due."""
        return self.start_ns + k * self.period_ns

    def last_due(self, now_ns: int | None = None) -> int:
        """The newest sample whose due time has come (-1 before the first)."""
        now = self.now_ns() if now_ns is None else now_ns
        return (now - self.start_ns) // self.period_ns

    def seconds_until(self, k: int) -> float:
        """Wall seconds until sample ``k`` is due (<= 0: due or overdue)."""
        return (self.due_ns(k) - self.now_ns()) * 1e-9


class LoopAccount:
    """Per-sample command deadlines, latencies, misses and stalls of a real-time loop (module docstring).

    Parameters
    ----------
    channels : the commands each sample awaits (e.g. ``("right", "left")``)
    period_ns : the sample period; a sample published a period or more after it was due is *stalled*
    """

    def __init__(self, channels: Iterable[str], period_ns: int):
        self.channels = tuple(channels)
        self.period_ns = int(period_ns)
        self.histogram = LatencyHistogram()
        self._published: dict[int, int] = {}  # sample -> wall ns it went out, until closed
        self._answered: dict[int, set[str]] = {}
        self._late_pending: dict[int, int] = {}  # closed late samples -> wall ns they went out
        self.samples = 0  # closed samples
        self.late = dict.fromkeys(self.channels, 0)  # per channel: samples closed without its command
        self.missed_samples = 0  # closed samples with at least one late command
        self.late_answers = 0  # answers that came after their sample was closed
        self.longest_miss_streak = 0
        self._streak = 0
        self.longest_stall_ns = 0
        self.stalled_samples = 0  # samples published a full period or more after their due time

    def published(self, k: int, wall_ns: int, due_ns: int | None = None) -> None:
        """Sample ``k`` went out at ``wall_ns`` (due at ``due_ns``: its lateness is a stall)."""
        self._published[k] = wall_ns
        self._answered[k] = set()
        if due_ns is not None:
            stall = wall_ns - due_ns
            self.longest_stall_ns = max(self.longest_stall_ns, stall)
            if stall >= self.period_ns:
                self.stalled_samples += 1

    def answered(self, channel: str, k: int, wall_ns: int) -> bool:
        """A command for sample ``k`` on ``channel`` came in at ``wall_ns``; True if before its deadline.

        Its latency is counted either way (a late answer shows in the histogram's tail); an
        answer for a sample never published (or a repeat) counts nothing.
        """
        sent = self._published.get(k)
        if sent is None:
            if k in self._late_pending:
                self.histogram.add(wall_ns - self._late_pending.pop(k))
                self.late_answers += 1
            return False
        answered = self._answered[k]
        if channel in answered:
            return True
        answered.add(channel)
        self.histogram.add(wall_ns - sent)
        return True

    def close(self, k: int) -> tuple[str, ...]:
        """The deadline of sample ``k`` has come: the channels that had not answered (late), counted."""
        sent = self._published.pop(k, None)
        answered = self._answered.pop(k, set())
        if sent is None:
            return ()
        late = tuple(c for c in self.channels if c not in answered)
        self.samples += 1
        for c in late:
            self.late[c] += 1
        if late:
            self.missed_samples += 1
            self._streak += 1
            self.longest_miss_streak = max(self.longest_miss_streak, self._streak)
            self._late_pending[k] = sent
            if len(self._late_pending) > 10000:  # (answers that never come: forget the oldest)
                self._late_pending.pop(next(iter(self._late_pending)))
        else:
            self._streak = 0
        return late

    @property
    def missed_fraction(self) -> float:
        """Fraction of closed samples with a late command (0 before the first)."""
        return self.missed_samples / self.samples if self.samples else 0.0

    def summary(self) -> dict:
        """Counts, percentiles (us), the longest stall (us) and the histogram, as plain values."""
        h = self.histogram
        out = {
            "rt_samples": self.samples,
            "rt_missed_samples": self.missed_samples,
            "rt_missed_fraction": self.missed_fraction,
            **{f"rt_late_{c}": n for c, n in self.late.items()},
            "rt_late_answers": self.late_answers,
            "rt_longest_miss_streak": self.longest_miss_streak,
            "rt_longest_stall_us": self.longest_stall_ns / 1000.0,
            "rt_stalled_samples": self.stalled_samples,
            "rt_latency_count": h.count,
            "rt_latency_mean_us": h.mean_us,
            "rt_latency_max_us": h.max_ns / 1000.0,
        }
        for q in PERCENTILES:
            out[f"rt_latency_p{q:g}_us"] = h.percentile_us(q)
        out["rt_latency_histogram_us"] = h.text()
        return out
