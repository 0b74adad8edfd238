"""The identification node: identify the plant parameters from live runs or from bags, write the parameter file.

``ros2 run tail_identification identification_node`` (node ``identification``):

* **Live**: it collects the rig's samples (strain, excitation force, base acceleration: a
  :class:`~tail_common.ros.collector.SampleCollector`) and the excitation segments. When the
  generator's progress (``/excitation/progress``) says ``"done"`` and every sample of the program has
  arrived, the collected record up to the program's end becomes one identification run
  (:class:`~tail_identification.pipeline.IdentificationRun`) with the rig description the plant
  (or a bridge) published for that run on ``/rig/description`` -- its rate, acquisition filter, full
  scale and clamped tail, which tell which experiment the run is -- and the collection restarts for
  the next experiment (start it after the node has logged the run). A run replaces an earlier one of
  the same kind.
* **Bags**: with ``bags`` set (comma-separated paths), the runs are read from those bags instead
  (:meth:`~tail_identification.pipeline.IdentificationRun.from_bag`).
* **When**: on the ``/identification/identify`` service (``std_srvs/Trigger``), and -- with
  ``identify_at_sweep_end`` -- after every live run once the runs the ``method`` needs are all there
  (``all``: both clamped tails and the coupled sweep).
* **Result**: :func:`~tail_identification.pipeline.identify`; the parameter file
  ``output_file`` (written atomically, loaded by the plant as is: ``model_file``), the report logged,
  and a JSON document on ``/identification/result`` (latched): ``{"ok": true, "method", "runs",
  "parameter_file", "parameters": {key: {"value", "low", "high", "std", "source"}}}``, or
  ``{"ok": false, "error": "..."}`` when the runs are refused (bad input: nothing is written).

Choices: the live rig's facts come from its description, never from parameters of this node (the rig
is their one owner; a bridge publishes the same description); an identification the input refuses is
published and logged as an error and leaves the node running; a malformed segment, progress report or
description is dropped, counted (``counters``) and logged, never fatal.
"""

from __future__ import annotations

import dataclasses
import json

from std_msgs.msg import String
from std_srvs.srv import Trigger

from tail_common.config import param, validate
from tail_common.errors import ConfigError
from tail_common.json_documents import decode_document
from tail_common.parameters import load_plant_parameters
from tail_common.rig_description import RigDescription
from tail_common.ros.collector import SampleCollector
from tail_common.ros.description import subscribe_rig_description
from tail_common.ros.node_main import run_node
from tail_common.files import check_output_file
from tail_common.ros.parameter_guard import guard_parameters
from tail_common.ros.parameters import config_from_node, declare_config, refuse_undeclared_overrides
from tail_common.ros.qos import LATCHED_QOS
from tail_common.segments import decode
from tail_common.topics import (
    IDENTIFICATION_RESULT_TOPIC,
    IDENTIFY_SERVICE,
    PROGRESS_SCHEMA,
    PROGRESS_TOPIC,
    SEGMENTS_TOPIC,
)

from .pipeline import METHODS, IdentificationRun, check_kinds, format_report, identify, write_parameter_file

__all__ = ["IdentificationNodeSettings", "IdentificationNode", "main"]

#: Wall period of the check whether a finished run's last samples have arrived, s.
POLL_PERIOD_S = 0.1


@dataclasses.dataclass(frozen=True)
class IdentificationNodeSettings:
    """Parameters of the identification node."""

    method: str = param("all", description="identification method", choices=METHODS)
    bags: str = param("", description="comma-separated bags to identify from instead of live runs (empty = live)")
    output_file: str = param("identified_plant_parameters.yaml", description="parameter file written")
    base_file: str = param("", description="parameter file supplying what is not identified (empty = shipped set)")
    identify_at_sweep_end: bool = param(True, description="identify after each live run once all needed are in")

    def __post_init__(self) -> None:
        validate(self)


class IdentificationNode(SampleCollector):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__("identification", **kwargs)
        declare_config(self, "", IdentificationNodeSettings())
        self.settings = config_from_node(self, "", IdentificationNodeSettings)
        refuse_undeclared_overrides(self)
        # What identify() will need is checked now, in one line, not at the first identify call.
        check_output_file(self.settings.output_file, "output_file")
        if self.settings.base_file:
            load_plant_parameters(self.settings.base_file)
        self.runs: dict[str, IdentificationRun] = {}
        self.result: dict | None = None
        self._segments: dict = {}
        self._end_ns: int | None = None
        self.rig: RigDescription | None = None
        self.counters = {"bad_segments": 0, "bad_progress": 0, "bad_rig_descriptions": 0}
        subscribe_rig_description(self, self._on_rig_description)
        self._publisher = self.create_publisher(String, IDENTIFICATION_RESULT_TOPIC, LATCHED_QOS)
        self.create_subscription(String, SEGMENTS_TOPIC, self._on_segment, LATCHED_QOS)
        self.create_subscription(String, PROGRESS_TOPIC, self._on_progress, LATCHED_QOS)
        identify = self.create_service(Trigger, IDENTIFY_SERVICE, self._on_identify)
        self.parameter_audit = guard_parameters(self, [identify])  # (read-only after start; callers logged)
        self.create_timer(POLL_PERIOD_S, self._finish_run)
        self.bag_paths = [p.strip() for p in self.settings.bags.split(",") if p.strip()]
        source = f"bags {', '.join(self.bag_paths)}" if self.bag_paths else "live runs"
        self.get_logger().info(f"identification ({self.settings.method}) from {source}; writes "
                               f"{self.settings.output_file}")

    # -- live runs ----------------------------------------------------------------------------------------
    def _on_rig_description(self, description: RigDescription | None, error: str | None) -> None:
        if description is None:
            self.counters["bad_rig_descriptions"] += 1
            self.get_logger().error(f"rejected rig description: {error}")
            return
        if self.rig is None or description.session_id != self.rig.session_id:
            self.get_logger().info(f"rig session {description.session_id}: {description.sample_rate_hz:g} Hz, "
                                   f"clamped tail {description.clamped_tail}")
        self.rig = description

    def _on_segment(self, msg: String) -> None:
        try:
            seg = decode(msg.data)
        except ConfigError as err:
            self.counters["bad_segments"] += 1
            self.get_logger().error(f"rejected excitation segment: {err}")
            return
        self._segments.setdefault(seg.index, seg)

    def _on_progress(self, msg: String) -> None:
        try:
            progress = decode_document(msg.data, PROGRESS_SCHEMA, "excitation progress")
        except ConfigError as err:
            self.counters["bad_progress"] += 1
            self.get_logger().error(f"rejected excitation progress: {err}")
            return
        if progress.get("done") is True and self._end_ns is None and self._segments:
            self._end_ns = max(s.start_ns for s in self._segments.values())

    def _finish_run(self) -> None:
        """Once the finished program's samples are all in: store the run, restart the collection."""
        if self._end_ns is None or self.rig is None:
            return
        rig = self.rig
        if self.latest_ns < self._end_ns - rig.sample_period_ns:
            return
        record = self.record()
        program = record.t_ns < self._end_ns  # (samples after the program's end are not part of the run)
        segments = tuple(self._segments[i] for i in sorted(self._segments))
        self.clear()
        self._segments, self._end_ns = {}, None
        try:
            run = IdentificationRun(f"live run {len(self.runs) + 1}", record.t_s[program], record.strain_ue[program],
                                    record.base_accel_g[program], segments, rig)
        except ConfigError as err:
            self._publish_error(str(err))
            return
        self.runs[run.kind] = run
        self.get_logger().info(f"{run.name}: {run.kind}, {len(record.t_s)} samples")
        if self.settings.identify_at_sweep_end:
            try:
                check_kinds([(r.name, r.kind) for r in self.runs.values()], self.settings.method)
            except ConfigError:
                return  # not all the runs the method needs are in yet
            self.identify()

    # -- identification -----------------------------------------------------------------------------------
    def identify(self) -> dict:
        """Identify from the bags or the live runs; writes, logs and publishes the result (module docstring)."""
        s = self.settings
        try:
            runs = ([IdentificationRun.from_bag(p) for p in self.bag_paths] if self.bag_paths
                    else list(self.runs.values()))
            base = load_plant_parameters(s.base_file) if s.base_file else None
            ident = identify(runs, s.method, base)
            write_parameter_file(s.output_file, ident)
        except ConfigError as err:
            return self._publish_error(str(err))
        self.get_logger().info(f"identified ({s.method}), wrote {s.output_file}:\n{format_report(ident)}")
        self.result = {"ok": True, "method": s.method, "runs": list(ident.runs), "parameter_file": s.output_file,
                       "parameters": {k: {"value": e.value, "low": e.low, "high": e.high, "std": e.std,
                                          "source": ident.sources[k]} for k, e in ident.estimates.items()}}
        self._publisher.publish(String(data=json.dumps(self.result)))
        return self.result

    def _publish_error(self, error: str) -> dict:
        self.get_logger().error(f"identification refused: {error}")
        self.result = {"ok": False, "error": error}
        self._publisher.publish(String(data=json.dumps(self.result)))
        return self.result

    def _on_identify(self, request, response):
        result = self.identify()
        response.success = bool(result["ok"])
        response.message = (f"wrote {result['parameter_file']}" if result["ok"] else result["error"])
        return response


def main(args=None) -> None:
    """Entry point of ``ros2 run tail_identification identification_node``."""
    raise SystemExit(run_node("identification", IdentificationNode, args))
