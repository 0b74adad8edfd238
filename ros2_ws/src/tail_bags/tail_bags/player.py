"""bag_player: publishes a bag back, with its original timing or at a rate factor (thin node over the reader).

* Messages go out as the recorded CDR bytes (publishers take ``bytes``),
  in bag-time order across segments, each at wall time
  ``start + (t - t_first) / rate`` (``rate`` 2 = twice as fast), never
  earlier; ``as_fast_as_possible`` drops the timing and publishes in batches
  of ``batch_messages`` per tick of a 1 ms timer, so the executor (Ctrl-C,
  in-process subscribers) is served between batches.
* ``/clock``: ``clock:=auto`` (default) replays the bag's own ``/clock`` when
  it is among the played topics (the plant's rig time, bytes unchanged) and
  otherwise generates one from bag time every ``clock_period_s``;
  ``generated`` always generates it (and does not replay the recorded one);
  ``off`` publishes no clock of its own.
* ``topics`` filters (``*`` = every topic), ``start_offset_s`` skips that
  much bag time from the start, ``loop`` starts over at the end (bag time,
  and so a generated clock, jumps back).
* Each topic is offered with the recorded reliability and durability
  (:func:`~tail_bags.qos.playback_qos`): latched topics such
  as the excitation segments stay latched. ``wait_for_subscribers`` holds the
  start until every played topic has that many subscribers (at most
  ``startup_timeout_s``), so a recorder replaying into a new bag misses nothing.
* With ``exit_when_done`` the process exits when the bag has been played.
"""

from __future__ import annotations

import dataclasses
import itertools
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg

from tail_common.config import param, validate
from tail_common.errors import BagError
from tail_common.ros.node_main import run_node
from tail_common.ros.parameters import config_from_node, declare_config, refuse_undeclared_overrides
from tail_common.ros.stamps import stamp_from_ns

from .qos import playback_qos
from .reader import bag_info, iter_messages
from .recorder import message_class
from .writer import BAG_METADATA_TOPIC

__all__ = ["PlayerSettings", "BagPlayerNode", "main"]

CLOCK_MODES = ("auto", "generated", "off")
_TICK_S = 0.001


@dataclasses.dataclass(frozen=True)
class PlayerSettings:
    """Parameters of the player node."""

    bag: str = param("", description="bag directory to play")
    rate: float = param(1.0, description="playback speed factor (2 = twice as fast)", gt=0.0)
    topics: tuple[str, ...] = param(("*",), description="topics to play; * = every topic")
    start_offset_s: float = param(0.0, description="skip this much bag time from the start", unit="s", ge=0.0)
    loop: bool = param(False, description="start over at the end")
    as_fast_as_possible: bool = param(False, description="ignore the timing; publish as fast as possible")
    batch_messages: int = param(100, description="messages per 1 ms tick when as fast as possible", ge=1)
    clock: str = param("auto", description="auto: the bag's /clock, else generated; generated; off",
                       choices=CLOCK_MODES)
    clock_period_s: float = param(0.005, description="bag-time period of a generated /clock", unit="s", gt=0.0)
    wait_for_subscribers: int = param(0, description="start once every played topic has this many subscribers",
                                      ge=0)
    startup_timeout_s: float = param(10.0, description="wall time to wait for those subscribers", unit="s", ge=0.0)
    publisher_depth: int = param(1000, description="KEEP_LAST depth of every publisher", ge=1)
    exit_when_done: bool = param(True, description="exit the process when the bag has been played")

    def __post_init__(self) -> None:
        validate(self)


class BagPlayerNode(Node):
    """Plays a bag; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__("bag_player", **kwargs)
        declare_config(self, "", PlayerSettings(), read_only=True)
        self.settings: PlayerSettings = config_from_node(self, "", PlayerSettings)
        refuse_undeclared_overrides(self)
        s = self.settings
        if not s.bag:
            raise BagError("bag is empty; pass the bag directory (-p bag:=<dir>)")
        self.info = bag_info(s.bag)
        # ``*`` leaves out the recorder's own metadata messages (named, they are played).
        everything = sorted(t for t in self.info.topics if t != BAG_METADATA_TOPIC)
        topics = everything if "*" in s.topics else [t for t in s.topics if t in self.info.topics]
        unknown = [t for t in s.topics if t != "*" and t not in self.info.topics]
        if unknown:
            raise BagError(f"topic {unknown[0]} is not in bag {self.info.path}; it holds "
                           f"{', '.join(sorted(self.info.topics))}")
        self.generate_clock = s.clock == "generated" or (s.clock == "auto" and "/clock" not in topics)
        if s.clock == "generated":
            topics = [t for t in topics if t != "/clock"]
        self.topics = topics
        self._topic_publishers = {
            t: self.create_publisher(message_class(self.info.topics[t].msgtype), t,
                                     playback_qos(self.info.topics[t].offered_qos, s.publisher_depth))
            for t in topics
        }
        self._clock_pub = (self.create_publisher(ClockMsg, "/clock", QoSProfile(depth=10))
                           if self.generate_clock else None)
        self.first_ns = self.info.start_ns + int(round(s.start_offset_s * 1e9))
        self.published = 0
        self.passes = 0
        self.done = False
        self.state = "waiting"
        self._stream = None
        self._next = None
        self.pass_started_wall_s = 0.0  # monotonic wall time of this pass's start: the schedule's origin
        self._next_tick_ns = self.first_ns
        self._deadline = time.monotonic() + s.startup_timeout_s
        self._timer = self.create_timer(_TICK_S, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"playing {self.info.path}: {len(topics)} topic(s), "
            f"{'as fast as possible' if s.as_fast_as_possible else f'rate {s.rate:g}'}"
            f"{', looping' if s.loop else ''}, clock "
            f"{'generated' if self.generate_clock else 'from the bag' if '/clock' in topics else 'off'}")

    def _subscribers_ready(self) -> bool:
        need = self.settings.wait_for_subscribers
        return all(p.get_subscription_count() >= need for p in self._topic_publishers.values())

    def _start_pass(self) -> None:
        self._stream = iter_messages(self.info, self.topics, start_ns=self.first_ns)
        self._next = next(self._stream, None)
        self.pass_started_wall_s = time.monotonic()
        self._next_tick_ns = self.first_ns
        self.passes += 1
        self.state = "playing"

    def _publish_clock_until(self, t_ns: int) -> None:
        while self._next_tick_ns <= t_ns:
            self._clock_pub.publish(ClockMsg(clock=stamp_from_ns(self._next_tick_ns)))
            self._next_tick_ns += int(round(self.settings.clock_period_s * 1e9))

    def _tick(self) -> None:
        s = self.settings
        if self.state == "waiting":
            if self._subscribers_ready() or time.monotonic() >= self._deadline:
                if not self._subscribers_ready():
                    self.get_logger().warn(f"not every topic has {s.wait_for_subscribers} subscriber(s) after "
                                           f"{s.startup_timeout_s:g} s: playing anyway")
                self._start_pass()
            else:
                return
        if self.state != "playing":
            return
        if s.as_fast_as_possible:
            budget, now_ns = s.batch_messages, None
        else:
            budget = None
            now_ns = self.first_ns + int((time.monotonic() - self.pass_started_wall_s) * s.rate * 1e9)
        for _ in itertools.count() if budget is None else range(budget):
            if self._next is None:
                break
            topic, t_ns, data = self._next
            if now_ns is not None and t_ns > now_ns:
                break
            if self._clock_pub is not None:
                self._publish_clock_until(t_ns)
            self._topic_publishers[topic].publish(data)
            self.published += 1
            self._next = next(self._stream, None)
        if self._clock_pub is not None and now_ns is not None and self._next is not None:
            self._publish_clock_until(min(now_ns, self._next[1]))
        if self._next is None:
            if s.loop:
                self._start_pass()
            else:
                self.state = "done"
                self.done = True
                self._timer.cancel()
                self.get_logger().info(f"played {self.published} messages")


def _exit_code(node: BagPlayerNode) -> int | None:
    return 0 if node.done and node.settings.exit_when_done else None


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_identification bag_player``."""
    raise SystemExit(run_node("bag_player", BagPlayerNode, args, exit_code=_exit_code))


if __name__ == "__main__":
    main()
