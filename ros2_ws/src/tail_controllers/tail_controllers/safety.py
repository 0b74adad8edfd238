"""Actuator safety, applied after every law so that no law can bypass it.

:class:`ActuatorSafety` sits between the law and the PZT:

* **input check** -- a strain sample that is NaN, infinite or beyond
  ``max_strain_ue`` is invalid: the law is not given it (the controller holds
  the last valid strain for its filters), the target command becomes 0 V and
  the sample is counted (the node reports it on ``/diagnostics`` at once);
* **amplitude** -- the command is clipped to +/- ``voltage_limit_v``; a
  non-finite law output counts as 0 V; each clipped sample is a limit hit and
  adds its sample interval to the saturation time;
* **slew rate** -- the command changes by at most ``slew_limit_v_per_s`` x
  the rig's sample period from the previous command (also on the way to 0 V
  after an invalid sample: with the default limits, 200 V reaches 0 V in
  2 ms); each limited sample is a slew hit. The step is per command, never per
  difference of the stamps the samples carry: a command acts for one sample
  of the rig however far apart the stamps of two samples are.

:class:`Watchdog` decides, from a monotonic wall clock, when strain has
stopped arriving. Then :meth:`ActuatorSafety.trip` counts the trip and
:meth:`ActuatorSafety.ramp_to_zero` gives the commands of the way down --
one slew step per sample period, like any other change: every path to 0 V
(watchdog, disable, an invalid sample) is slew-limited, and when strain comes
back the law resumes from wherever the ramp got. The watchdog measures
silence only while its own process runs (:class:`tail_common.supervision.SilenceTimer`):
a stall of the controller's process is not taken for a silent rig.
"""

from __future__ import annotations

import math

from tail_common.supervision import SilenceTimer

from .settings import SafetySettings

__all__ = ["ActuatorSafety", "Watchdog"]


class ActuatorSafety:
    """Input check, amplitude and slew limits, with counters (module docstring)."""

    def __init__(self, settings: SafetySettings):
        self.settings = settings
        self.voltage_v = 0.0  # the last command (the actuator starts at 0 V)
        self.invalid_samples = 0
        self.invalid_commands = 0
        self.amplitude_limit_hits = 0
        self.slew_limit_hits = 0
        self.saturation_time_s = 0.0
        self.watchdog_trips = 0

    def strain_is_valid(self, strain_ue: float) -> bool:
        """False (and counted) for NaN, inf or a strain beyond ``max_strain_ue``."""
        if abs(strain_ue) <= self.settings.max_strain_ue:  # False for NaN
            return True
        self.invalid_samples += 1
        return False

    def limit(self, target_v: float, interval_s: float, period_s: float | None = None) -> float:
        """The command actually sent for a law's ``target_v``, ``interval_s`` after the previous one.

        ``period_s`` is the rig's sample period, the time one command acts
        (default ``interval_s``): the slew step is ``slew_limit_v_per_s x
        period_s``; ``interval_s`` only adds to the saturation time.
        """
        limit = self.settings.voltage_limit_v
        if not math.isfinite(target_v):
            self.invalid_commands += 1
            target_v = 0.0
        if target_v > limit or target_v < -limit:
            target_v = limit if target_v > 0.0 else -limit
            self.amplitude_limit_hits += 1
            self.saturation_time_s += interval_s
        step = self.settings.slew_limit_v_per_s * (interval_s if period_s is None else period_s)
        previous = self.voltage_v
        if target_v > previous + step:
            target_v = previous + step
            self.slew_limit_hits += 1
        elif target_v < previous - step:
            target_v = previous - step
            self.slew_limit_hits += 1
        self.voltage_v = target_v
        return target_v

    def trip(self) -> None:
        """The watchdog tripped: from now on the way down is :meth:`ramp_to_zero` (counted)."""
        self.watchdog_trips += 1

    def ramp_to_zero(self, period_s: float) -> float:
        """The next command of the way to 0 V: one slew step (``slew x period_s``) closer, never past 0 V."""
        step = self.settings.slew_limit_v_per_s * period_s
        v = self.voltage_v
        self.voltage_v = 0.0 if abs(v) <= step else v - step if v > 0.0 else v + step
        return self.voltage_v


class Watchdog:
    """Expires when no strain sample has been fed for ``timeout_s`` of the process's own running time.

    ``max_check_gap_s``: a check that comes later than this after the previous
    one counts only this much silence (the process itself was stalled; the
    samples may be queued behind the check) -- see :class:`SilenceTimer`.
    """

    def __init__(self, timeout_s: float, max_check_gap_s: float = 0.25):
        self.timeout_s = timeout_s
        self._silence = SilenceTimer(max_check_gap_s)
        self._fed = False
        self.tripped = False

    @property
    def stalls(self) -> int:
        """Checks that came late (the process was stalled)."""
        return self._silence.stalls

    @property
    def longest_stall_s(self) -> float:
        """Longest gap between two checks, s."""
        return self._silence.longest_stall_s

    def feed(self, now_s: float) -> None:
        """A strain sample arrived."""
        self._silence.restart(now_s)
        self._fed = True
        self.tripped = False

    def expired(self, now_s: float) -> bool:
        """True once per silence: the first check at which ``timeout_s`` of silence has accrued."""
        if not self._fed:
            return False
        silence = self._silence.elapsed(now_s)
        if self.tripped or silence < self.timeout_s:
            return False
        self.tripped = True
        return True
