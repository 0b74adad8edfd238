"""Wall-clock supervision that a stall of the supervising process cannot fool.

Every wall-clock fallback of the graph -- the plant's command and segment
timeouts, the controller's watchdog and segment wait -- measures how long
something has *not* happened, checked by a periodic timer. On a loaded
machine the supervising process itself can be descheduled, or blocked on the
disk, for longer than the timeout; when it runs again its timer check may
come before the messages that arrived in the meantime, and a plain
``now - last_event`` would call a live peer dead.

:class:`SilenceTimer` therefore counts silence only while the supervisor
runs: each check adds the time since the previous check, but at most
``max_check_gap_s`` (a check later than that means the checker was stalled;
the stall is counted and its length kept). A timeout then needs silence seen
over several timely checks. A real silence still expires -- each check adds
up to ``max_check_gap_s`` -- so a supervisor that is slow on every check
fires later, never never.

The clock is injectable (``clock``: seconds, monotonic), so tests drive it
explicitly; the nodes pass ``time.monotonic``.
"""

from __future__ import annotations

import time
from typing import Callable

__all__ = ["SilenceTimer", "MAX_CHECK_GAP_S"]

#: A supervision check later than this after the previous one means the supervising process was stalled
#: (its timers run every 50 ms or faster).
MAX_CHECK_GAP_S = 0.25


class SilenceTimer:
    """Silence since the last :meth:`restart`, as seen by periodic checks (module docstring)."""

    def __init__(self, max_check_gap_s: float = MAX_CHECK_GAP_S, clock: Callable[[], float] = time.monotonic):
        self.max_check_gap_s = float(max_check_gap_s)
        self.clock = clock
        self._since: float | None = None  # the last restart
        self._last: float | None = None  # the last restart or check
        self._discounted_s = 0.0  # stall time since the restart that does not count as silence
        self.stalls = 0
        self.longest_stall_s = 0.0

    def restart(self, now_s: float | None = None) -> None:
        """The awaited thing happened (a sample, an answer): silence starts again from 0."""
        now = self.clock() if now_s is None else now_s
        self._since = self._last = now
        self._discounted_s = 0.0

    def elapsed(self, now_s: float | None = None) -> float:
        """Check now: the silence (s) since the restart, each gap between checks counted at most ``max_check_gap_s``."""
        now = self.clock() if now_s is None else now_s
        if self._since is None:
            self.restart(now)
            return 0.0
        gap = now - self._last
        self._last = now
        if gap > self.max_check_gap_s:
            self.stalls += 1
            self.longest_stall_s = max(self.longest_stall_s, gap)
            self._discounted_s += gap - self.max_check_gap_s
        return max(0.0, now - self._since - self._discounted_s)
