"""excitation_generator: the lab's signal generator and experiment program as a ROS 2 node.

It expands an :class:`~tail_excitation.programs.ExcitationProgram` (from
``program_file``, or a single sine/quiet step given by parameters) into
segments and publishes each one ``lookahead_s`` of rig time before it
applies, on a latched topic, so the plant never has to wait for it in normal
operation. It follows rig time on ``/clock`` and reports progress (step, stage,
time left) on ``/excitation/progress`` and in its log.

With ``min_segment_subscribers`` it holds the program until that many
subscriptions are matched to its segments topic (the graph sets the plant
plus each controller): in lockstep the plant waits for the first segment, so
every controller then has the program before the first sample however long
discovery takes (a controller waits only ``segment_wait_s`` for a segment).
It waits at most ``subscriber_wait_s`` of wall time, then starts and warns.

Every segment names the rig session it is for (``session_id``; empty = the
session of the first rig description on ``/rig/description``): the plant and
the controllers drop segments of another session, so two graphs on one domain
do not drive each other's rig. The program is held until the session is known.
"""

from __future__ import annotations

import dataclasses
import json
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from tail_common.json_documents import encode_document
from tail_common.ros.description import subscribe_rig_description
from tail_common.ros.node_main import run_node
from tail_common.ros.parameter_guard import guard_parameters
from tail_common.ros.parameters import config_from_node, declare_config, declare_value, refuse_undeclared_overrides
from tail_common.ros.qos import LATCHED_QOS
from tail_common.ros.stamps import ns_from_stamp
from tail_common.segments import OPEN_END, Segment, encode, shifted
from tail_common.session import check_session_id
from tail_common.topics import PROGRAM_SCHEMA, PROGRAM_TOPIC, PROGRESS_SCHEMA, PROGRESS_TOPIC, SEGMENTS_TOPIC

from .generator_settings import GeneratorSettings, program_from_settings
from .programs import program_to_mapping

__all__ = ["ExcitationGeneratorNode", "main"]


class ExcitationGeneratorNode(Node):
    """Publishes the program's segments ahead of rig time; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__("excitation_generator", **kwargs)
        declare_config(self, "", GeneratorSettings(), read_only=True)
        self.settings: GeneratorSettings = config_from_node(self, "", GeneratorSettings)
        session_id = declare_value(self, "session_id", "", "rig session the segments are for; empty = the session "
                                   "of the first rig description", read_only=True)
        self.session_id: str | None = check_session_id(session_id) if session_id else None
        self.program = program_from_settings(self.settings)
        self._segments = self.program.segments()
        self._segment_pub = self.create_publisher(String, SEGMENTS_TOPIC, LATCHED_QOS)
        self._progress_pub = self.create_publisher(String, PROGRESS_TOPIC, LATCHED_QOS)
        # The program itself, latched: what a recorder stores in the bag's metadata.
        self._program_pub = self.create_publisher(String, PROGRAM_TOPIC, LATCHED_QOS)
        self._program_pub.publish(String(data=encode_document(PROGRAM_SCHEMA,
                                                              {"program": program_to_mapping(self.program)})))
        self.create_subscription(ClockMsg, "/clock", self._on_clock, 10)
        self._description_sub = subscribe_rig_description(self, self._on_rig_description)
        self._published: list[Segment] = []
        self._offset_ns: int | None = None
        self._last_progress_ns = None
        self._last_step = None
        self._wall_mark = None
        self.done = False
        self._hold_until = time.monotonic() + self.settings.subscriber_wait_s
        self._hold_timer = None
        if self.settings.start_time_s >= 0.0:
            if self._subscribers_ready():
                self._begin(int(round(self.settings.start_time_s * 1e9)))
            else:
                self._hold_timer = self.create_timer(0.05, self._check_hold,
                                                     clock=Clock(clock_type=ClockType.STEADY_TIME))
        refuse_undeclared_overrides(self)
        self.parameter_audit = guard_parameters(self)  # (read-only after start; who tried, logged)
        duration = self.program.duration_s
        self.get_logger().info(
            f"program: {self.program.step_count()} step(s), {self.program.output} output, "
            f"{'until stopped' if duration is None else f'{duration:g} s'}"
        )

    def _on_rig_description(self, description, error) -> None:
        if description is not None and self.session_id is None:
            self.session_id = description.session_id
            self.get_logger().info(f"segments for the rig session {self.session_id} ({description.source})")

    def _subscribers_ready(self) -> bool:
        if self.session_id is None:
            return False  # (held until the rig names its session: without it every segment would be dropped)
        if self._segment_pub.get_subscription_count() >= self.settings.min_segment_subscribers:
            return True
        if time.monotonic() < self._hold_until:
            return False
        self.get_logger().warn(
            f"only {self._segment_pub.get_subscription_count()} of {self.settings.min_segment_subscribers} segment "
            f"subscribers after {self.settings.subscriber_wait_s:g} s: starting the program anyway")
        self._hold_until = float("-inf")  # warn once
        return True

    def _check_hold(self) -> None:
        if self._offset_ns is None and self._subscribers_ready():
            self._hold_timer.cancel()
            self._begin(int(round(self.settings.start_time_s * 1e9)))

    def _begin(self, offset_ns: int) -> None:
        self._offset_ns = offset_ns
        self._wall_mark = (time.monotonic(), offset_ns)
        self._publish_until(offset_ns)

    def _publish_until(self, t_ns: int) -> None:
        horizon = t_ns + int(round(self.settings.lookahead_s * 1e9))
        while not self._published or (
            self._published[-1].end_ns != OPEN_END and self._published[-1].start_ns <= horizon
        ):
            seg = next(self._segments, None)
            if seg is None:
                break
            seg = dataclasses.replace(shifted(seg, self._offset_ns), session_id=self.session_id)
            self._published.append(seg)
            self._segment_pub.publish(String(data=encode(seg)))

    def _on_clock(self, msg: ClockMsg) -> None:
        t_ns = ns_from_stamp(msg.clock)
        if self._offset_ns is None:
            if self.settings.start_time_s >= 0.0 or not self._subscribers_ready():
                return  # held for subscribers (start_time_s >= 0: the hold timer begins the program)
            self._begin(t_ns)
        self._publish_until(t_ns)
        self._report(t_ns)

    def _current(self, t_ns: int) -> Segment | None:
        for seg in reversed(self._published):
            if seg.start_ns <= t_ns:
                return seg
        return None

    def _report(self, t_ns: int) -> None:
        seg = self._current(t_ns)
        if seg is None or seg.step is None:
            return
        step = (seg.step.index, seg.step.stage)
        periodic = (self._last_progress_ns is None
                    or t_ns - self._last_progress_ns >= self.settings.progress_period_s * 1e9)
        if step == self._last_step and not periodic:
            return
        self._last_progress_ns = t_ns
        end = self.program.duration_s
        left = None if end is None else max(0.0, end + self._offset_ns * 1e-9 - t_ns * 1e-9)
        stage_left = None if seg.end_ns == OPEN_END else (seg.end_ns - t_ns) * 1e-9
        done = seg.step.kind == "end"
        report = {
            "schema": PROGRESS_SCHEMA, "t_s": t_ns * 1e-9, "segment": seg.index,
            "step_index": seg.step.index, "step_count": seg.step.count, "label": seg.step.label,
            "stage": seg.step.stage, "stage_time_left_s": stage_left, "program_time_left_s": left, "done": done,
        }
        self._progress_pub.publish(String(data=json.dumps(report)))
        if step != self._last_step:
            wall0, t0 = self._wall_mark
            rate = (t_ns - t0) * 1e-9 / max(time.monotonic() - wall0, 1e-9)
            eta = f", ETA {left / rate:.0f} s wall" if left is not None and rate > 0 else ""
            if done:
                self.get_logger().info("program complete")
            else:
                self.get_logger().info(
                    f"step {seg.step.index + 1}/{seg.step.count} {seg.step.label} ({seg.step.stage})"
                    + (f", {left:.1f} s of program left{eta}" if left is not None else ""))
        self._last_step = step
        self.done = done


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_plant_sim excitation_generator``."""
    raise SystemExit(run_node("excitation_generator", ExcitationGeneratorNode, args))


if __name__ == "__main__":
    main()
