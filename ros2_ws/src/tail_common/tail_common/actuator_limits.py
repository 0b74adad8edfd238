"""The rig's hardware limits on the PZT drive, enforced by the side that drives the amplifiers.

The controllers limit their own commands (``tail_controllers.safety``), but a
controller can be misconfigured, dead or replaced by a hostile publisher, so
the node that drives the hardware -- the plant simulator, or a rig bridge --
applies the rig's own limits to every voltage it is about to apply,
whatever it received: :class:`ActuatorLimiter`.

* **amplitude**: clipped to +/- ``max_voltage_v``; a non-finite target counts as 0 V;
* **slew**: each applied voltage differs from the one applied at the previous sample by at most
  ``max_slew_v_per_s`` x the rig's sample period -- per sample of the rig's clock, never per
  difference of the stamps a command carries (stamps are the sender's to choose);
* every clipped, slewed or invalid target is counted per tail.

The same limiter makes every fallback to 0 V a ramp: a tail whose controller
stopped answering gets the target 0 V and reaches it at the slew limit.

The limits are facts of the rig (the rig file, published in the rig
description); :func:`check_within_limits` bounds a controller's configured
limits by them.
"""

from __future__ import annotations

import math

from .errors import ConfigError

__all__ = ["ActuatorLimiter", "check_within_limits"]


def check_within_limits(voltage_limit_v: float, slew_limit_v_per_s: float, max_voltage_v: float,
                        max_slew_v_per_s: float, who: str) -> None:
    """Refuse controller limits beyond the rig's hardware limits (one line naming both)."""
    if not voltage_limit_v <= max_voltage_v:
        raise ConfigError(f"{who}: safety.voltage_limit_v = {voltage_limit_v:g} V exceeds the rig's hardware limit "
                          f"of {max_voltage_v:g} V; set safety.voltage_limit_v <= {max_voltage_v:g}")
    if not slew_limit_v_per_s <= max_slew_v_per_s:
        raise ConfigError(f"{who}: safety.slew_limit_v_per_s = {slew_limit_v_per_s:g} V/s exceeds the rig's hardware "
                          f"slew limit of {max_slew_v_per_s:g} V/s; set safety.slew_limit_v_per_s <= "
                          f"{max_slew_v_per_s:g}")


class ActuatorLimiter:
    """Amplitude and slew limits of ``n`` PZT channels at the rig's sample period (module docstring).

    ``period_s`` is the rig's sample period: the slew step is
    ``max_slew_v_per_s * period_s`` per applied sample (computed exactly as a
    controller computes its own step, so a controller configured at the
    hardware limit is never limited twice).
    """

    def __init__(self, max_voltage_v: float, max_slew_v_per_s: float, period_s: float, n: int = 2):
        if not (max_voltage_v > 0 and max_slew_v_per_s > 0 and period_s > 0):
            raise ConfigError(f"actuator limits must be > 0: {max_voltage_v!r} V, {max_slew_v_per_s!r} V/s, "
                              f"period {period_s!r} s")
        self.max_voltage_v = float(max_voltage_v)
        self.max_slew_v_per_s = float(max_slew_v_per_s)
        self.step_v = self.max_slew_v_per_s * period_s
        self.voltage_v = [0.0] * n  # the voltages applied now (the amplifiers start at 0 V)
        self.clipped = [0] * n
        self.slewed = [0] * n
        self.invalid = [0] * n

    def apply(self, i: int, target_v: float) -> float:
        """The voltage channel ``i`` is driven with for the next sample when ``target_v`` was asked for."""
        if not math.isfinite(target_v):
            self.invalid[i] += 1
            target_v = 0.0
        limit = self.max_voltage_v
        if target_v > limit or target_v < -limit:
            self.clipped[i] += 1
            target_v = limit if target_v > 0.0 else -limit
        previous = self.voltage_v[i]
        step = self.step_v
        if target_v > previous + step:
            target_v = previous + step
            self.slewed[i] += 1
        elif target_v < previous - step:
            target_v = previous - step
            self.slewed[i] += 1
        self.voltage_v[i] = target_v
        return target_v

    def counts(self, names) -> dict[str, int]:
        """Counters by name (``clipped_commands_right``, ...), for diagnostics."""
        out = {}
        for i, name in enumerate(names):
            out[f"clipped_commands_{name}"] = self.clipped[i]
            out[f"slew_limited_commands_{name}"] = self.slewed[i]
            out[f"invalid_commands_{name}"] = self.invalid[i]
        return out
