"""Versioned JSON documents on ``std_msgs/String`` topics: one defensive decoder for all of them.

The rig's low-rate control-plane messages -- excitation segments, progress,
the program, the rig description -- are JSON objects with a ``schema`` key
(``<name>/<version>``). Text from a topic is untrusted: :func:`decode_document`
turns anything that is not such an object (not a string, too long, not JSON,
nested too deeply, of another schema) into a one-line :class:`ConfigError`,
never another exception.
"""

from __future__ import annotations

import json
import math
from typing import Any

from .errors import ConfigError

__all__ = ["decode_document", "encode_document", "MAX_DOCUMENT_BYTES"]

#: Largest document accepted (a segment of random samples is the largest the rig publishes: ~1 s at 2 kHz,
#: two channels, about 90 kB).
MAX_DOCUMENT_BYTES = 4 * 1024 * 1024


def _no_constants(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def decode_document(text: Any, schema: str, what: str, max_bytes: int = MAX_DOCUMENT_BYTES) -> dict:
    """The JSON object ``text`` holds, without its ``schema`` key, if that is ``schema``; else ConfigError."""
    if not isinstance(text, str):
        raise ConfigError(f"{what} must be JSON text, got {type(text).__name__}")
    if len(text) > max_bytes:
        raise ConfigError(f"{what} is {len(text)} bytes long; accepted: at most {max_bytes}")
    try:
        doc = json.loads(text, parse_constant=_no_constants)
    except (ValueError, RecursionError) as err:
        raise ConfigError(f"{what} is not JSON ({str(err).splitlines()[0][:80]})") from None
    if not isinstance(doc, dict) or doc.get("schema") != schema:
        found = doc.get("schema") if isinstance(doc, dict) else None
        raise ConfigError(f"{what} has schema {found!r:.60}, expected {schema!r}")
    return {k: v for k, v in doc.items() if k != "schema"}


def encode_document(schema: str, body: dict) -> str:
    """JSON text of ``body`` under ``schema`` (floats round-trip exactly; NaN and inf are refused)."""
    for value in body.values():
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{schema} document holds a non-finite number")
    return json.dumps({"schema": schema, **body}, separators=(",", ":"), allow_nan=False)
