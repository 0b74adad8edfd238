"""cbc_driver: the outer loop of a control-based continuation as a ROS 2 node (thin: the science is cbc_driver.py).

It takes the excitation generator's place on the graph: it publishes the
excitation segments (``/excitation/segments``, latched), each trial's settle
segment carrying the controllers' new ``cbc`` references and gains as program
``controller`` events, and computes the next ones from what the rig did. It

* waits for the rig description (the sample period) and, with
  ``min_segment_subscribers``, until that many subscriptions are matched to its
  segments (the plant plus every controller), then publishes the first trial;
* subscribes both tails' ``strain`` and the controlled tails' ``command`` and
  hands each sample, paired by stamp, to
  :class:`~tail_controllers.cbc_driver.ContinuationDriver`; a plant in lockstep
  waits for a segment it does not have, so the next trial is computed from
  exactly the samples before it, whatever the machine's speed (a sample whose
  command never came -- a controller timed out -- is passed on with the last
  command, as the plant holds it, and counted);
* publishes every point, accepted or not, on ``/cbc/points`` (JSON, latched:
  the bag records it beside the raw samples) and logs it;
* when the continuation is done publishes an open-ended quiet segment that
  switches the controllers' output off, and sets ``done``.
"""

from __future__ import annotations

import collections
import dataclasses
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from tail_common.config import param, validate
from tail_common.json_documents import encode_document
from tail_common.parameters import TAILS, load_plant_parameters, tail_index
from tail_common.rig_description import RigDescription
from tail_common.ros.description import subscribe_rig_description
from tail_common.ros.node_main import run_node
from tail_common.ros.parameters import config_from_node, declare_config, declare_value
from tail_common.ros.qos import LATCHED_QOS, LOCKSTEP_QOS
from tail_common.ros.stamps import ns_from_stamp
from tail_common.segments import encode
from tail_common.topics import CBC_POINT_SCHEMA, CBC_POINTS_TOPIC, SEGMENTS_TOPIC, command_topic, strain_topic

from .cbc_driver import PRIMARY_S_CURVE, CBCDriverSettings, CBCPoint, ContinuationDriver, default_driver_settings

__all__ = ["DriverNodeSettings", "CBCDriverNode", "main"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class DriverNodeSettings:
    """The node's own settings (the continuation's are ``cbc.*``)."""

    min_segment_subscribers: int = param(0, description="hold the first trial until this many subscriptions are "
                                         "matched to the segments topic (0 = start at once)", ge=0)
    subscriber_wait_s: float = param(30.0, description="wall time the first trial is held for "
                                     "min_segment_subscribers", unit="s", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)


class CBCDriverNode(Node):
    """Publishes the continuation's segments and points; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__("cbc_driver", **kwargs)
        model_file = declare_value(self, "model_file", "", "plant parameter file the rig facts (actuator gains, "
                                   "exciter conversion, eta) come from; empty = the shipped one", read_only=True)
        plant = load_plant_parameters(model_file or None)
        declare_config(self, "", DriverNodeSettings(), read_only=True)
        defaults = default_driver_settings(plant, **PRIMARY_S_CURVE)
        declare_config(self, "cbc", defaults, read_only=True)
        self.node_settings: DriverNodeSettings = config_from_node(self, "", DriverNodeSettings)
        self.settings: CBCDriverSettings = config_from_node(self, "cbc", CBCDriverSettings)
        self.driver: ContinuationDriver | None = None
        self.done = False
        self.counters = {"held_commands": 0, "stale_samples": 0}
        self._segment_pub = self.create_publisher(String, SEGMENTS_TOPIC, LATCHED_QOS)
        self._point_pub = self.create_publisher(String, CBC_POINTS_TOPIC, LATCHED_QOS)
        self._rows: collections.OrderedDict[int, list] = collections.OrderedDict()
        self._last_stamp = -1
        self._last_voltage = [0.0, 0.0]
        self._controlled = [tail in self.settings.tails for tail in TAILS]
        for tail in TAILS:
            self.create_subscription(JointState, strain_topic(tail), lambda m, t=tail: self._on_strain(t, m),
                                     LOCKSTEP_QOS)
            if tail in self.settings.tails:
                self.create_subscription(JointState, command_topic(tail), lambda m, t=tail: self._on_command(t, m),
                                         LOCKSTEP_QOS)
        self._description: RigDescription | None = None
        self._description_sub = subscribe_rig_description(self, self._on_rig_description)
        self._hold_until = time.monotonic() + self.node_settings.subscriber_wait_s
        self._hold_timer = self.create_timer(0.05, self._check_start, clock=Clock(clock_type=ClockType.STEADY_TIME))
        s = self.settings
        self.get_logger().info(f"control-based continuation: {s.excitation} at {s.frequency_hz:g} Hz, tails "
                               f"{', '.join(s.tails)}, A {s.start_ue:g} .. {s.stop_ue:g} ue in {s.step_ue:g} ue; "
                               "waiting for the rig description")

    # -- start ----------------------------------------------------------------------------
    def _on_rig_description(self, description: RigDescription | None, error: str | None) -> None:
        if description is None:
            self.get_logger().error(f"rejected rig description: {error}")
        elif self._description is None:
            self._description = description

    def _check_start(self) -> None:
        if self._description is None:
            return
        count = self._segment_pub.get_subscription_count()
        if count < self.node_settings.min_segment_subscribers and time.monotonic() < self._hold_until:
            return
        if count < self.node_settings.min_segment_subscribers:
            self.get_logger().warn(f"only {count} of {self.node_settings.min_segment_subscribers} segment subscribers "
                                   f"after {self.node_settings.subscriber_wait_s:g} s: starting anyway")
        self._hold_timer.cancel()
        period_ns = int(round(1e9 / self._description.sample_rate_hz))
        self.driver = ContinuationDriver(self.settings, period_ns)
        self._publish()

    # -- samples --------------------------------------------------------------------------
    def _row(self, stamp: int) -> list | None:
        if stamp <= self._last_stamp:
            self.counters["stale_samples"] += 1
            return None
        row = self._rows.get(stamp)
        if row is None:
            row = self._rows[stamp] = [None, None, None, None]
        return row

    def _on_strain(self, tail: str, msg: JointState) -> None:
        stamp = ns_from_stamp(msg.header.stamp)
        if stamp in self._rows and self._rows[stamp][tail_index(tail)] is not None:
            return  # a re-sent sample
        row = self._row(stamp)
        if row is not None and msg.position:
            row[tail_index(tail)] = float(msg.position[0])
            self._deliver()

    def _on_command(self, tail: str, msg: JointState) -> None:
        row = self._row(ns_from_stamp(msg.header.stamp))
        if row is not None and msg.effort:
            row[2 + tail_index(tail)] = float(msg.effort[0])
            self._deliver()

    def _complete(self, row: list) -> bool:
        return row[0] is not None and row[1] is not None and all(
            row[2 + i] is not None for i in (0, 1) if self._controlled[i])

    def _deliver(self) -> None:
        """Hand the complete rows to the driver in stamp order (a row overtaken by a complete one goes too)."""
        if self.driver is None:
            return
        newest_complete = max((s for s, r in self._rows.items() if self._complete(r)), default=None)
        while self._rows and newest_complete is not None:
            stamp, row = next(iter(self._rows.items()))
            if stamp > newest_complete:
                break
            self._rows.popitem(last=False)
            if row[0] is None or row[1] is None:
                self.counters["stale_samples"] += 1
                continue
            for i in (0, 1):
                if not self._controlled[i]:
                    row[2 + i] = 0.0
                elif row[2 + i] is None:
                    row[2 + i] = self._last_voltage[i]
                    self.counters["held_commands"] += 1
            self._last_voltage = [row[2], row[3]]
            self._last_stamp = stamp
            self.driver.take(stamp, (row[0], row[1]), (row[2], row[3]))
        self._publish()

    def _publish(self) -> None:
        for segment in self.driver.segments():  # (bound to the rig's session, as the generator's: issue 18)
            segment = dataclasses.replace(segment, session_id=self._description.session_id)
            self._segment_pub.publish(String(data=encode(segment)))
        for point in self.driver.new_points():
            self._point_pub.publish(String(data=encode_document(CBC_POINT_SCHEMA, point.to_document())))
            self._log(point)
        if self.driver.done and not self.done:
            self.done = True
            accepted = sum(p.accepted for p in self.driver.points)
            self.get_logger().info(f"continuation done: {accepted} of {len(self.driver.points)} points accepted")

    def _log(self, point: CBCPoint) -> None:
        first = self.settings.tails[0]
        text = (f"point {point.index + 1}: A {point.amplitude_ue[tail_index(first)]:.3f} ue, "
                f"F {point.forcing_g:.5f} g, "
                f"control fundamental {point.fundamental_invasiveness[first]:.3%} of the excitation, "
                f"{point.newton_iterations} iteration(s), {point.rig_time_s:.1f} s")
        if point.accepted:
            self.get_logger().info(text)
        else:
            self.get_logger().warn(f"{text}: {point.status}: {point.reason}")


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_controllers cbc_driver``."""
    raise SystemExit(run_node("cbc_driver", CBCDriverNode, args))


if __name__ == "__main__":
    main()
