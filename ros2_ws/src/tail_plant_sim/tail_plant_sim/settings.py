"""How the plant simulator node drives the simulated rig (as opposed to what the rig is: ``tail_model.rig.RigConfig``).

ROS-free, so that the bring-up and the offline tools can read and check plant
settings without importing the node.
"""

from __future__ import annotations

import dataclasses

from tail_common.config import param, validate
from tail_common.parameters import TAILS

__all__ = ["PlantNodeSettings", "WAIT_CHOICES", "STATUS_NAME"]

#: The plant node's status name on /diagnostics.
STATUS_NAME = "plant_simulator: rig"

WAIT_CHOICES = ("both", "right", "left", "none")


@dataclasses.dataclass(frozen=True)
class PlantNodeSettings:
    """How the node drives the rig (as opposed to what the rig is: RigConfig)."""

    mode: str = param("lockstep", description="lockstep (deterministic) or realtime (wall clock)",
                      choices=("lockstep", "realtime"))
    wait_for_controllers: str = param("both", description="tails whose commands the plant waits for",
                                      choices=WAIT_CHOICES)
    wait_for_excitation: bool = param(True, description="wait for the excitation generator's first segment")
    min_strain_subscribers: int = param(
        0, description="also wait until each strain topic has this many subscribers (e.g. recorders)", ge=0)
    command_timeout_s: float = param(1.0, description="wall time before a missing answer is a timeout (a "
                                     "controller's first answer: startup_timeout_s)",
                                     unit="s", gt=0.0)
    resend_period_s: float = param(0.1, description="re-send an unanswered sample after this wall time",
                                   unit="s", gt=0.0)
    startup_timeout_s: float = param(10.0, description="wall time to wait for controllers and excitation at start",
                                     unit="s", ge=0.0)
    clock_period_samples: int = param(100, description="publish /clock every this many samples", ge=1)
    duration_s: float = param(0.0, description="stop after this much rig time; 0 = run until stopped",
                              unit="s", ge=0.0)
    shutdown_when_done: bool = param(False, description="exit the process when the run ends or faults")
    diagnostics_period_s: float = param(1.0, description="wall period of /diagnostics", unit="s", gt=0.0)
    realtime_priority: int = param(50, description="realtime mode: SCHED_FIFO priority of the plant's threads; "
                                   "0 = the default scheduler", ge=0, le=99)
    lock_memory: bool = param(True, description="realtime mode: lock the plant's memory (mlockall)")
    pacing_subscribers: int = param(
        0, description="lockstep: subscribers acknowledging samples on /rig/sample_ack (a recorder) that the plant "
        "never runs more than pacing_window_samples ahead of", ge=0)
    pacing_window_samples: int = param(
        1000, description="most samples the plant runs ahead of the slowest pacing subscriber; below the "
        "subscribers' history depth", ge=1, le=4000)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def awaited_tails(self) -> tuple[str, ...]:
        """Tails whose controller answers are awaited in lockstep."""
        return {"both": TAILS, "none": ()}.get(self.wait_for_controllers, (self.wait_for_controllers,))
