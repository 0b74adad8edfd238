"""The identification node: identify the plant parameters from live runs or from bags, write the parameter file.

``ros2 run tail_identification identification_node`` (node ``identification``):

* **Live**: it collects the rig's samples (strain, excitation force, base acceleration: a
  :class:`~tail_identification.collector.SampleCollector`) and the excitation segments. When the
  generator's progress (``/excitation/progress``) says ``"done"`` and every sample of the program has
  arrived, the collected record up to the program's end becomes one identification run
  (:class:`~tail_identification.identification.IdentificationRun`) with the node's ``rig.*``
  parameters -- the rig configuration the plant runs with (the same rig file or overrides; set
  ``rig.clamped_tail`` to what the plant clamps, it can be changed between runs) -- and the
  collection restarts for the next experiment (start it after the node has logged the run). A run
  replaces an earlier one of the same kind.
* **Bags**: with ``bags`` set (comma-separated paths), the runs are read from those bags instead
  (:meth:`~tail_identification.identification.IdentificationRun.from_bag`).
* **When**: on the ``/identification/identify`` service (``std_srvs/Trigger``), and -- with
  ``identify_at_sweep_end`` -- after every live run once the runs the ``method`` needs are all there
  (``all``: both clamped tails and the coupled sweep).
* **Result**: :func:`~tail_identification.identification.identify`; the parameter file
  ``output_file`` (written atomically, loaded by the plant as is: ``model_file``), the report logged,
  and a JSON document on ``/identification/result`` (latched): ``{"ok": true, "method", "runs",
  "parameter_file", "parameters": {key: {"value", "low", "high", "std", "source"}}}``, or
  ``{"ok": false, "error": "..."}`` when the runs are refused (bad input: nothing is written).

Choices where the issue is silent: the live rig configuration comes from the node's own ``rig.*``
parameters (not read from the plant: a rig bridge has no simulator parameters to read); an
identification the input refuses is published and logged as an error and leaves the node running.
"""

from __future__ import annotations

import dataclasses
import json

from std_msgs.msg import String
from std_srvs.srv import Trigger
from tail_plant_sim.config import ConfigError, param, validate
from tail_plant_sim.parameters import load_plant_parameters
from tail_plant_sim.rig import RigConfig, load_rig_config
from tail_plant_sim.ros_io import (IDENTIFICATION_RESULT_TOPIC, IDENTIFY_SERVICE, LATCHED_QOS, PROGRESS_TOPIC,
                                   SEGMENTS_TOPIC, run_node)
from tail_plant_sim.ros_params import config_from_node, declare_config, declare_value
from tail_plant_sim.segments import decode

from .collector import SampleCollector
from .identification import METHODS, IdentificationRun, check_kinds, format_report, identify, write_parameter_file

__all__ = ["IdentificationNodeSettings", "IdentificationNode", "main"]

#: Wall period of the check whether a finished run's last samples have arrived, s.
POLL_PERIOD_S = 0.1


@dataclasses.dataclass(frozen=True)
class IdentificationNodeSettings:
    """Parameters of the identification node (besides ``rig.*``, the live rig configuration)."""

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
        rig_file = declare_value(self, "rig_file", "", "rig configuration file of the live runs; empty = defaults")
        declare_config(self, "rig", load_rig_config(rig_file or None), read_only=False)
        declare_config(self, "", IdentificationNodeSettings())
        self.settings = config_from_node(self, "", IdentificationNodeSettings)
        self.runs: dict[str, IdentificationRun] = {}
        self.result: dict | None = None
        self._segments: dict = {}
        self._end_ns: int | None = None
        self._publisher = self.create_publisher(String, IDENTIFICATION_RESULT_TOPIC, LATCHED_QOS)
        self.create_subscription(String, SEGMENTS_TOPIC, self._on_segment, LATCHED_QOS)
        self.create_subscription(String, PROGRESS_TOPIC, self._on_progress, LATCHED_QOS)
        self.create_service(Trigger, IDENTIFY_SERVICE, self._on_identify)
        self.create_timer(POLL_PERIOD_S, self._finish_run)
        self.bag_paths = [p.strip() for p in self.settings.bags.split(",") if p.strip()]
        source = f"bags {', '.join(self.bag_paths)}" if self.bag_paths else "live runs"
        self.get_logger().info(f"identification ({self.settings.method}) from {source}; writes "
                               f"{self.settings.output_file}")

    # -- live runs ----------------------------------------------------------------------------------------
    def _on_segment(self, msg: String) -> None:
        seg = decode(msg.data)
        self._segments.setdefault(seg.index, seg)

    def _on_progress(self, msg: String) -> None:
        progress = json.loads(msg.data)
        if progress.get("done") and self._end_ns is None and self._segments:
            self._end_ns = max(s.start_ns for s in self._segments.values())

    def _finish_run(self) -> None:
        """Once the finished program's samples are all in: store the run, restart the collection."""
        if self._end_ns is None:
            return
        rig = config_from_node(self, "rig", RigConfig)
        if self.latest_ns < self._end_ns - round(1e9 / rig.sample_rate_hz):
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
