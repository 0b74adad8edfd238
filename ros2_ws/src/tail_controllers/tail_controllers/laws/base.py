"""What every control law shares: the tail it controls, the sample it sees, the interface it implements."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

from ..settings import ControllerSettings

__all__ = ["ControlledTail", "LawInput", "ControlLaw"]


@dataclasses.dataclass(frozen=True)
class ControlledTail:
    """What a law knows of its tail: w_i (rad/s), K (ue/(s^2 V)), voltage limit (V), name, sample rate (Hz)."""

    natural_frequency_rad_s: float
    actuator_gain_ue_per_s2_v: float
    voltage_limit_v: float
    tail: str = ""
    sample_rate_hz: float = 0.0


class LawInput(NamedTuple):
    """One sample as a law sees it.

    ``excitation_response_hz``: response frequency from the excitation
    generator (None when unknown); ``estimated_response_hz``: from the
    tracker (None until locked).
    """

    t_s: float
    period_s: float
    strain_ue: float
    velocity_ue_per_s: float
    excitation_response_hz: float | None
    estimated_response_hz: float | None


class ControlLaw:
    """Interface: ``step(sample) -> voltage_v`` once per sample, in order; ``configure`` keeps the state."""

    name = "abstract"

    def __init__(self, tail: ControlledTail, settings: ControllerSettings):
        self.tail = tail
        self.configure(settings)

    def configure(self, settings: ControllerSettings) -> None:
        """Take new gains, damping or tuning without resetting the state."""

    def step(self, sample: LawInput) -> float:
        """Voltage (V) answering ``sample``."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget all state."""

    @property
    def filter_frequency_hz(self) -> float | None:
        """Current absorber frequency w_f / 2 pi, None for laws without a filter."""
        return None
