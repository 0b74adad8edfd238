"""Per-tail control laws, ROS-free and discrete-time.

A law turns the measured strain of its tail at each sample into an actuator
voltage, keeping whatever state it needs between samples::

    law.step(t_s, strain_ue) -> voltage_v     # one call per sample, in order
    law.reset()                               # back to the initial state

Laws are written in the model units of DESIGN.md (strain in ue, time in s)
and convert to volts explicitly through the tail's actuator gain.
"""

from __future__ import annotations

__all__ = ["ControlLaw", "ZeroLaw", "LAWS"]


class ControlLaw:
    """Interface of a control law (see the module docstring)."""

    name = "abstract"

    def step(self, t_s: float, strain_ue: float) -> float:
        """Voltage (V) answering the sample at ``t_s`` with measured ``strain_ue``."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget all state."""


class ZeroLaw(ControlLaw):
    """Open loop: answers every sample with 0 V (the pass-through controller of the lockstep loop)."""

    name = "zero"

    def step(self, t_s: float, strain_ue: float) -> float:
        return 0.0


#: Laws by the name the controller node's ``law`` parameter takes.
LAWS = {ZeroLaw.name: ZeroLaw}
