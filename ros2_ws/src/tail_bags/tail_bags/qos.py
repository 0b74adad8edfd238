"""QoS between the live graph and a bag: what publishers offered, what a recorder requests, what a player offers.

* :func:`offered_profile` turns a publisher's QoS as the graph reports it
  (``get_publishers_info_by_topic``) into the rosbags ``Qos`` stored in the
  bag. Jazzy's recorder stores exactly these reported profiles; the graph
  reports history ``unknown`` with depth 0, and an infinite duration as
  2^63 - 1 ns, which becomes ``sec: 9223372036, nsec: 854775807`` as in
  Jazzy's metadata.yaml.
* :func:`subscription_qos` is the recorder's request: reliable only if every
  known publisher is, transient local only if every one is (rosbag2's
  ``adapt_request_to_offers``), so it matches all of them and receives latched
  messages. History is KEEP_LAST with a large depth rather than rosbag2's
  KEEP_ALL: a KEEP_ALL reliable reader that falls behind makes a Fast DDS
  writer block, and the recorder must never block the control loop.
* :func:`playback_qos` is the player's offer: the recorded reliability and
  durability when all recorded profiles agree (rosbag2's
  ``adapt_offer_to_recorded_offers``), otherwise reliable and volatile; deadline,
  lifespan and liveliness are left at their defaults.
"""

from __future__ import annotations

from typing import Sequence

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

__all__ = ["offered_profile", "subscription_qos", "playback_qos"]


def _time(duration) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return QosTime(sec, nsec)


def offered_profile(profile: QoSProfile) -> Qos:
    """A publisher's QoS (as the graph reports it) in the form stored in the bag."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_time(profile.deadline),
        lifespan=_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos(offers: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """The recorder's subscription QoS for a topic whose publishers offer ``offers``."""
    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def playback_qos(recorded: Sequence[Qos], depth: int) -> QoSProfile:
    """The player's publisher QoS for a topic recorded with ``recorded`` offers."""
    reliability, durability = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    if recorded and len({(q.reliability, q.durability) for q in recorded}) == 1:
        if recorded[0].reliability == QosReliability.BEST_EFFORT:
            reliability = ReliabilityPolicy.BEST_EFFORT
        if recorded[0].durability == QosDurability.TRANSIENT_LOCAL:
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability)
