"""Experiment metadata stored in every bag: what ran, with which parameters, software and seed.

ROS-free. The document is JSON in the bag's ``metadata.yaml`` under
``custom_data["tail_testbed.experiment"]`` (rosbag2's own place for user
metadata: a string map that ``ros2 bag info`` and every rosbag2 reader keep),
so a reader gets it back from the bag alone, without the live graph::

    {
      "schema": "tail_testbed_experiment/1",
      "wall_clock_start": "2026-05-01T12:00:00.123456Z",   # when the recording started (UTC)
      "wall_clock_start_ns": 1777636800123456000,
      "seed": {"rig.seed": 0, "excitation_program.seed": 0},
      "packages": {"tail_common": "0.2.0", ..., "rclpy": "7.1.5", "rosbags": "0.11.9", "python": "3.11.7"},
      "source_revision": "3f42cf8...",                         # git commit of the checkout, if any
      "nodes": {"/plant_simulator": {"parameters": {"rig.seed": 0, ...},
                                     "source": "direct" | "parameter_services",
                                     "captured_wall_ns": ...}, ...},
      "excitation_program": {...},                             # the program as /excitation/program carried it
      "rig_description": {...},                                # /rig/description: rate, filter, clamped tail, ...
      "experiment": {...}                                      # the experiment file, when run by the runner
    }

``nodes`` holds every node's full parameter set at the start of the run
(read directly in-process, through the standard ``list_parameters`` /
``get_parameters`` services across processes); parameters changed while
running are in the bag's ``/parameter_events`` topic. ``seed`` collects the
seeds that make the run reproducible: the plant's measurement noise
(``rig.seed``) and the excitation program's random steps.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import pathlib
import platform
import subprocess
from typing import Any, Mapping

__all__ = [
    "iso_utc",
    "EXPERIMENT_KEY",
    "EXPERIMENT_SCHEMA",
    "package_versions",
    "source_revision",
    "experiment_metadata",
    "encode_metadata",
    "decode_metadata",
]

EXPERIMENT_KEY = "tail_testbed.experiment"
EXPERIMENT_SCHEMA = "tail_testbed_experiment/1"

#: Distributions whose versions are recorded (importlib.metadata names).
_DISTRIBUTIONS = ("tail_common", "tail_model", "tail_excitation", "tail_plant_sim", "tail_controllers", "tail_bags",
                  "tail_identification", "tail_analysis", "tail_bringup", "rclpy", "rosbags", "numpy", "scipy",
                  "PyYAML")


def package_versions() -> dict[str, str | None]:
    """Versions of the testbed's packages and its main dependencies (None if not installed), and Python's."""
    out: dict[str, str | None] = {}
    for name in _DISTRIBUTIONS:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    out["python"] = platform.python_version()
    return out


def source_revision() -> str | None:
    """Git commit (with ``-dirty`` if modified) of the checkout this module runs from, or None."""
    here = pathlib.Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty", "--abbrev=40"],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    if rev.returncode != 0:
        return None
    return rev.stdout.strip() or None


def _plain(value: Any) -> Any:
    """JSON-able copy of a parameter value (tuples and arrays become lists)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        return [_plain(v) for v in (value.tolist() if hasattr(value, "tolist") else value)]
    if isinstance(value, bytes):
        return list(value)
    return value


def iso_utc(t_ns: int) -> str:
    """ISO 8601 UTC text of a wall-clock time in ns since the epoch (microseconds, ``Z``)."""
    start = datetime.datetime.fromtimestamp(t_ns // 1000 / 1e6, tz=datetime.timezone.utc)
    return start.isoformat(timespec="microseconds").replace("+00:00", "Z")


def experiment_metadata(*, wall_clock_start_ns: int, nodes: Mapping[str, Mapping[str, Any]],
                        excitation_program: Mapping[str, Any] | None = None,
                        rig_description: Mapping[str, Any] | None = None,
                        experiment: Mapping[str, Any] | None = None,
                        packages: Mapping[str, str | None] | None = None,
                        revision: str | None = None) -> dict:
    """The metadata document (see the module docstring).

    Parameters
    ----------
    wall_clock_start_ns : wall-clock time the recording started (ns since the epoch)
    nodes : fully qualified node name -> {"parameters": {...}, "source": ..., "captured_wall_ns": ...}
    excitation_program : the program mapping, if known
    rig_description : the rig description (``tail_common.rig_description``) as a mapping, if known
    experiment : the experiment file's document, if the run came from one
    packages, revision : defaults to :func:`package_versions` and :func:`source_revision`
    """
    seed: dict[str, int] = {}
    for entry in nodes.values():
        params = entry.get("parameters", {})
        if "rig.seed" in params:
            seed["rig.seed"] = params["rig.seed"]
    if excitation_program is not None and "seed" in excitation_program:
        seed["excitation_program.seed"] = excitation_program["seed"]
    return {
        "schema": EXPERIMENT_SCHEMA,
        "wall_clock_start": iso_utc(wall_clock_start_ns),
        "wall_clock_start_ns": int(wall_clock_start_ns),
        "seed": seed,
        "packages": dict(package_versions() if packages is None else packages),
        "source_revision": revision,
        "nodes": {name: _plain(entry) for name, entry in sorted(nodes.items())},
        "excitation_program": _plain(excitation_program) if excitation_program is not None else None,
        "rig_description": _plain(rig_description) if rig_description is not None else None,
        "experiment": _plain(experiment) if experiment is not None else None,
    }


def encode_metadata(document: Mapping[str, Any]) -> str:
    """JSON text stored in ``custom_data`` (NaN and infinity are refused: JSON has neither)."""
    return json.dumps(document, sort_keys=True, allow_nan=False)


def decode_metadata(text: str | None) -> dict | None:
    """Parse the stored document; None if the bag has none; ValueError if it is not this schema."""
    if text is None:
        return None
    doc = json.loads(text)
    if not isinstance(doc, dict) or doc.get("schema") != EXPERIMENT_SCHEMA:
        raise ValueError(f"experiment metadata has schema {doc.get('schema') if isinstance(doc, dict) else None!r}, "
                         f"expected {EXPERIMENT_SCHEMA!r}")
    return doc
