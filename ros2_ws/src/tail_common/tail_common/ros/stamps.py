"""Header stamps <-> integer nanoseconds, exactly (the rig's sample times are whole nanoseconds)."""

from __future__ import annotations

from builtin_interfaces.msg import Time

__all__ = ["stamp_from_ns", "ns_from_stamp"]


def stamp_from_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds (exact)."""
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def ns_from_stamp(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (exact)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec
