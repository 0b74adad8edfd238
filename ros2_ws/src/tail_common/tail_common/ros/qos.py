"""QoS profiles of the rig's topics (one place, used by every node, the recorder and the tests)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["LOCKSTEP_QOS", "LATCHED_QOS"]

#: Samples and commands: reliable (lockstep must not lose a sample), volatile. The depth is the
#: publisher's retransmission history: a subscriber the lockstep does not wait for (a bag recorder in
#: another process, starved of CPU for a while) still gets every sample if it falls behind by less than
#: this many (2.5 s of rig time at 2 kHz); history is allocated as it is used.
LOCKSTEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: Program segments and progress: a late joiner gets what was published before it.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
