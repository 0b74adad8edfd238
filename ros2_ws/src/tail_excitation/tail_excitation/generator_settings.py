"""The excitation generator's settings and the program they select (ROS-free: tools read them without the node)."""

from __future__ import annotations

import dataclasses

from tail_common.config import param, validate
from tail_common.parameters import TAILS
from tail_common.segments import OUTPUTS

from .programs import ExcitationProgram, PluckEvent, QuietStep, SineStep, load_program

__all__ = ["GeneratorSettings", "program_from_settings"]


@dataclasses.dataclass(frozen=True)
class GeneratorSettings:
    """Parameters of the generator node; the inline program is used when ``program_file`` is empty."""

    program_file: str = param("", description="excitation program YAML; empty = the inline program below")
    output: str = param("shaker", description="inline program: shaker (parametric) or exciter (direct)",
                        choices=OUTPUTS)
    kind: str = param("sine", description="inline program: sine or quiet", choices=("sine", "quiet"))
    amplitude_g: float = param(0.0, description="inline sine amplitude", unit="g", ge=0.0)
    frequency_hz: float = param(18.0, description="inline sine frequency", unit="Hz", gt=0.0)
    phase_rad: float = param(0.0, description="inline sine phase at its start", unit="rad")
    duration_s: float = param(0.0, description="inline program length; 0 = until stopped", unit="s", ge=0.0)
    pluck_tail: str = param("none", description="inline pluck: which tail", choices=("none",) + TAILS)
    pluck_at_s: float = param(0.5, description="inline pluck time", unit="s", ge=0.0)
    pluck_strain_ue: float = param(5.0, description="inline pluck release strain", unit="ue")
    start_time_s: float = param(0.0, description="rig time of the program's t = 0; < 0 = the first /clock received",
                                unit="s")
    lookahead_s: float = param(2.0, description="publish segments this far ahead of rig time", unit="s", gt=0.0)
    progress_period_s: float = param(1.0, description="progress report period in rig time", unit="s", gt=0.0)
    min_segment_subscribers: int = param(0, description="hold the program until this many subscriptions are matched "
                                         "to the segments topic (0 = start at once)", ge=0)
    subscriber_wait_s: float = param(30.0, description="wall time the program is held for min_segment_subscribers",
                                     unit="s", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)


def program_from_settings(s: GeneratorSettings) -> ExcitationProgram:
    """The program a node with these settings runs."""
    if s.program_file:
        return load_program(s.program_file)
    step = (SineStep(s.amplitude_g, s.frequency_hz, s.duration_s, s.phase_rad) if s.kind == "sine"
            else QuietStep(s.duration_s))
    plucks = () if s.pluck_tail == "none" else (PluckEvent(s.pluck_at_s, s.pluck_tail, s.pluck_strain_ue),)
    return ExcitationProgram(output=s.output, steps=(step,), events=plucks)
