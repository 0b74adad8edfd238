"""Versioned weight files of chapter 4's networks: one JSON file per tail.

A file holds one tail's trained emulator and its neurocontrollers (one per
reference model), the scaling both networks were trained with, the sample
rate, and the training metadata (settings, seeds, data, costs, the command
that made it)::

    {"format": "tail_controllers.neural_weights", "version": 1,
     "tail": "right", "sample_rate_hz": 1000.0,
     "scaling": {"strain_scale_ue": ..., "voltage_scale_v": ...},
     "emulator": {"network": "5-5-1", "output_activation": "linear", "theta": [...]},
     "controllers": {"zero": {"network": "2-5-1", "output_activation": "tanh",
                              "reference": {"kind": ..., "natural_frequency_hz": ..., "damping_ratio": ...},
                              "scaling": {...}, "theta": [...], "training": {...}}, ...},
     "training": {...}}

Weights are written with Python's shortest round-trip float repr, so a file
read back gives the trained weights bit for bit.

:func:`load_weights` refuses, with one line saying which, a file that is not
a weight file or of another version, a file for another tail, for another
sample rate, or whose input scaling differs from the expected one (a
neurocontroller is only valid with the scaling it was trained through; each
controller entry records its own and must match the file's).
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
from typing import Any, Mapping

from tail_common.errors import ConfigError
from tail_common.files import read_text_file
from tail_common.parameters import TAILS
from tail_common.resources import package_config_path

from .neural_network import MLP, Scaling
from .neuro_models import (
    CONTROLLER_NETWORK,
    EMULATOR_NETWORK,
    REFERENCE_KINDS,
    Emulator,
    Neurocontroller,
    ReferenceModel,
)

__all__ = ["FORMAT", "VERSION", "NeuralWeights", "save_weights", "load_weights", "shipped_weights_path"]

#: The ``format`` tag of a weight file.
FORMAT = "tail_controllers.neural_weights"
#: Current file version (a file of another version is refused).
VERSION = 1
#: Largest weight file read (the shipped ones are about 10 kB).
MAX_FILE_BYTES = 4 * 1024 * 1024


@dataclasses.dataclass(frozen=True, eq=False)
class NeuralWeights:
    """One tail's emulator and neurocontrollers (by reference kind) with their provenance."""

    tail: str
    sample_rate_hz: float
    emulator: Emulator
    controllers: Mapping[str, Neurocontroller]
    references: Mapping[str, ReferenceModel]
    training: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    controller_training: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)

    @property
    def scaling(self) -> Scaling:
        """The input/output scaling of both networks."""
        return self.emulator.scaling

    def controller(self, kind: str) -> Neurocontroller:
        """The neurocontroller trained for reference ``kind`` (:class:`ConfigError` if the file has none)."""
        if kind not in self.controllers:
            raise ConfigError(f"the {self.tail} tail's weight file has no neurocontroller for the {kind!r} reference; "
                              f"it has: {', '.join(sorted(self.controllers)) or 'none'}")
        return self.controllers[kind]


def _network_entry(network: MLP, theta) -> dict[str, Any]:
    return {"network": network.describe(), "output_activation": network.output_activation,
            "theta": [float(v) for v in theta]}


def _scaling_entry(scaling: Scaling) -> dict[str, float]:
    return {"strain_scale_ue": scaling.strain_scale_ue, "voltage_scale_v": scaling.voltage_scale_v}


def save_weights(path: str | pathlib.Path, weights: NeuralWeights) -> None:
    """Write ``weights`` as a version-:data:`VERSION` JSON file (parent directories created)."""
    controllers = {}
    for kind, controller in weights.controllers.items():
        ref = weights.references[kind]
        controllers[kind] = {**_network_entry(CONTROLLER_NETWORK, controller.theta),
                             "reference": {"kind": ref.kind, "natural_frequency_hz": ref.natural_frequency_hz,
                                           "damping_ratio": ref.damping_ratio},
                             "scaling": _scaling_entry(controller.scaling),
                             "training": dict(weights.controller_training.get(kind, {}))}
    document = {"format": FORMAT, "version": VERSION, "tail": weights.tail,
                "sample_rate_hz": float(weights.sample_rate_hz), "scaling": _scaling_entry(weights.scaling),
                "emulator": _network_entry(EMULATOR_NETWORK, weights.emulator.theta),
                "controllers": controllers, "training": dict(weights.training)}
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=1) + "\n")


def _describe(scaling: Scaling) -> str:
    return f"strain {scaling.strain_scale_ue:.6g} ue, voltage {scaling.voltage_scale_v:.6g} V"


def _get(mapping: Any, key: str, where: str) -> Any:
    if not isinstance(mapping, Mapping) or key not in mapping:
        raise ConfigError(f"{where}: missing {key!r}; not a complete neural weight file")
    return mapping[key]


def _read_scaling(entry: Any, where: str) -> Scaling:
    try:
        return Scaling(_get(entry, "strain_scale_ue", where), _get(entry, "voltage_scale_v", where))
    except ValueError as err:
        raise ConfigError(f"{where}: {err}") from None


def _read_theta(entry: Any, network: MLP, where: str) -> list[float]:
    if _get(entry, "network", where) != network.describe() or entry.get("output_activation") != \
            network.output_activation:
        raise ConfigError(f"{where}: a {entry.get('network')!r} network with {entry.get('output_activation')!r} "
                          f"output; expected {network.describe()} with {network.output_activation!r} output")
    theta = _get(entry, "theta", where)
    if (not isinstance(theta, list) or len(theta) != network.n_parameters
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in theta)):
        raise ConfigError(f"{where}: theta must be {network.n_parameters} finite numbers")
    return theta


def load_weights(path: str | pathlib.Path, tail: str, sample_rate_hz: float,
                 scaling: Scaling | None = None) -> NeuralWeights:
    """Read a weight file for ``tail`` at ``sample_rate_hz``; ``scaling``: the input scaling expected (None: any).

    Raises :class:`ConfigError` (one line, naming the file and what differs)
    for an unreadable or malformed file, another format or version, another
    tail, another sample rate, or another input scaling (the file's own, or a
    controller's against its emulator's).
    """
    path = pathlib.Path(path)
    where = f"neural weight file {path}"
    text = read_text_file(path, "neural weight file")
    if len(text) > MAX_FILE_BYTES:
        raise ConfigError(f"{where} is {len(text)} bytes; a weight file is a few kB (at most {MAX_FILE_BYTES})")
    try:
        document = json.loads(text)
    except ValueError as err:
        raise ConfigError(f"{where} is not JSON: {str(err)[:120]}") from None
    except RecursionError:
        raise ConfigError(f"{where} is nested too deeply to be a weight file") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise ConfigError(f"{where} is not a neural weight file (format {FORMAT!r} expected)")
    if document.get("version") != VERSION:
        raise ConfigError(f"{where} is version {document.get('version')!r}; this software reads version {VERSION}")
    file_tail = _get(document, "tail", where)
    if file_tail != tail:
        raise ConfigError(f"{where} is for the {file_tail} tail, not the {tail} tail; use the {tail} tail's file")
    file_rate = _get(document, "sample_rate_hz", where)
    if not isinstance(file_rate, (int, float)) or float(file_rate) != float(sample_rate_hz):
        raise ConfigError(f"{where} was trained at sample rate {file_rate!r} Hz, the controller runs at "
                          f"{float(sample_rate_hz):g} Hz; the networks are valid only at their own rate")
    file_scaling = _read_scaling(_get(document, "scaling", where), where + " scaling")
    if scaling is not None and file_scaling != scaling:
        raise ConfigError(f"{where} has input scaling {_describe(file_scaling)}, expected {_describe(scaling)}: "
                          "networks trained with another scaling")
    emulator = Emulator(_read_theta(_get(document, "emulator", where), EMULATOR_NETWORK, where + " emulator"),
                        file_scaling)
    controllers, references, training = {}, {}, {}
    entries = _get(document, "controllers", where)
    if not isinstance(entries, Mapping):
        raise ConfigError(f"{where}: controllers must be a mapping of reference kind to controller")
    for kind, entry in entries.items():
        at = f"{where} controller {kind!r}"
        if kind not in REFERENCE_KINDS:
            raise ConfigError(f"{at}: unknown reference kind; accepted: {', '.join(REFERENCE_KINDS)}")
        controller_scaling = _read_scaling(_get(entry, "scaling", at), at + " scaling")
        if controller_scaling != file_scaling:
            raise ConfigError(f"{at} has input scaling {_describe(controller_scaling)}, its emulator "
                              f"{_describe(file_scaling)}: it was trained through another emulator")
        ref = _get(entry, "reference", at)
        try:
            references[kind] = ReferenceModel(_get(ref, "kind", at), float(file_rate),
                                              float(_get(ref, "natural_frequency_hz", at)),
                                              float(_get(ref, "damping_ratio", at)))
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{at}: {err}") from None
        if references[kind].kind != kind:
            raise ConfigError(f"{at}: its reference is {references[kind].kind!r}")
        controllers[kind] = Neurocontroller(_read_theta(entry, CONTROLLER_NETWORK, at), file_scaling)
        training[kind] = entry.get("training", {})
    return NeuralWeights(file_tail, float(file_rate), emulator, controllers, references,
                         document.get("training", {}), training)


def shipped_weights_path(tail: str) -> pathlib.Path:
    """The weight file shipped for ``tail``: ``config/neural_weights_<tail>.json`` of the package."""
    if tail not in TAILS:
        raise ConfigError(f"tail {tail!r} is unknown; accepted: {', '.join(TAILS)}")
    return package_config_path("tail_controllers", __file__, f"neural_weights_{tail}.json")
