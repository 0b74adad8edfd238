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
  (t_k - t_k-1) from the previous command (also on the way to 0 V after an
  invalid sample: with the default limits, 200 V reaches 0 V in 2 ms); each
  limited sample is a slew hit.

:class:`Watchdog` decides, from a monotonic wall clock, when strain has
stopped arriving; the node then publishes 0 V at once (the one change not
slew-limited: the loop is dead and no further sample will come) and
:meth:`ActuatorSafety.trip` makes the next command ramp from 0 V.
"""

from __future__ import annotations

import math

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

    def limit(self, target_v: float, interval_s: float) -> float:
        """The command actually sent for a law's ``target_v``, ``interval_s`` after the previous one."""
        limit = self.settings.voltage_limit_v
        if not math.isfinite(target_v):
            self.invalid_commands += 1
            target_v = 0.0
        if target_v > limit or target_v < -limit:
            target_v = limit if target_v > 0.0 else -limit
            self.amplitude_limit_hits += 1
            self.saturation_time_s += interval_s
        step = self.settings.slew_limit_v_per_s * interval_s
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
        """The watchdog drove the actuator to 0 V: the next command ramps from there."""
        self.voltage_v = 0.0
        self.watchdog_trips += 1


class Watchdog:
    """Expires when no strain sample has been fed for ``timeout_s`` (monotonic wall-clock seconds)."""

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s
        self._last_s: float | None = None
        self.tripped = False

    def feed(self, now_s: float) -> None:
        """A strain sample arrived."""
        self._last_s = now_s
        self.tripped = False

    def expired(self, now_s: float) -> bool:
        """True once per silence: the first check at least ``timeout_s`` after the last sample."""
        if self.tripped or self._last_s is None or now_s - self._last_s < self.timeout_s:
            return False
        self.tripped = True
        return True
