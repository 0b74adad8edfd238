"""A study point's plant: the base parameters with the point's plant fields scaled or set."""

from __future__ import annotations

from typing import Any, Mapping

from tail_common.parameters import TAILS, PlantParameters

__all__ = ["changes_for"]


def _apply(base: PlantParameters, scale: Mapping[str, float], values: Mapping[str, float]) -> PlantParameters:
    changes: dict[str, Any] = {t: {} for t in TAILS}
    for key, factor in scale.items():
        changes_for(changes, key, _get(base, key) * factor)
    for key, value in values.items():
        changes_for(changes, key, value)
    return base.replace(**{k: v for k, v in changes.items() if v != {} or k not in TAILS})


def changes_for(changes: dict, key: str, value: float) -> None:
    """Put ``value`` for dotted plant field ``key`` (``right.x`` or ``coupling_per_s2``) into ``changes``."""
    parts = key.split(".")
    if len(parts) == 2:
        changes[parts[0]][parts[1]] = float(value)
    else:
        changes[parts[0]] = float(value)


def _get(params: PlantParameters, key: str) -> float:
    parts = key.split(".")
    return float(getattr(params.tail(parts[0]), parts[1]) if len(parts) == 2 else getattr(params, parts[0]))
