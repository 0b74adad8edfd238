"""Expose a config dataclass as ROS 2 parameters and build it back, validated.

Fields are flattened with dots (``model.right.natural_frequency_hz``), each
declared with a descriptor carrying its description, unit and accepted range,
so ``ros2 param describe`` documents the node. Overrides given on the command
line (``-p``) or in ``--params-file`` replace the defaults; the resulting
values are validated by the same :func:`~tail_common.config.from_mapping`
the offline tools use.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from ..config import check_number, describe_range, flatten, from_mapping, to_mapping, unflatten
from ..errors import ConfigError

__all__ = ["declare_config", "config_from_node", "declare_value", "refuse_undeclared_overrides"]

#: Parameters ROS itself reads from overrides without a declaration by the node (QoS overrides).
_ROS_OWN_PREFIXES = ("qos_overrides.",)


def _leaf_fields(cls: type, prefix: str = "") -> dict[str, tuple[Any, dict]]:
    """Flattened name -> (annotation, metadata) of a config dataclass."""
    out: dict[str, tuple[Any, dict]] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        name = f"{prefix}.{f.name}" if prefix else f.name
        if dataclasses.is_dataclass(hints[f.name]):
            out.update(_leaf_fields(hints[f.name], name))
        else:
            out[name] = (hints[f.name], dict(f.metadata))
    return out


def _ros_type(annotation: Any) -> int:
    if annotation is float:
        return ParameterType.PARAMETER_DOUBLE
    if annotation is int:
        return ParameterType.PARAMETER_INTEGER
    if annotation is bool:
        return ParameterType.PARAMETER_BOOL
    if annotation is str:
        return ParameterType.PARAMETER_STRING
    if typing.get_origin(annotation) is tuple:
        item = typing.get_args(annotation)[0]
        return {
            float: ParameterType.PARAMETER_DOUBLE_ARRAY,
            int: ParameterType.PARAMETER_INTEGER_ARRAY,
            str: ParameterType.PARAMETER_STRING_ARRAY,
            bool: ParameterType.PARAMETER_BOOL_ARRAY,
        }[item]
    raise TypeError(f"no ROS parameter type for {annotation!r}")


#: The open ends of a descriptor's range: the largest finite double, the int64 limits.
FLOAT_LIMIT = sys.float_info.max
INT_MIN, INT_MAX = -(2**63), 2**63 - 1


def _descriptor(name: str, annotation: Any, meta: dict, read_only: bool) -> ParameterDescriptor:
    desc = ParameterDescriptor(
        name=name,
        type=_ros_type(annotation),
        description=f"{meta.get('description', '')} [{describe_range(meta)}]",
        read_only=read_only,
    )
    lo = meta.get("ge") if meta.get("ge") is not None else meta.get("gt")
    hi = meta.get("le") if meta.get("le") is not None else meta.get("lt")
    # Every number has a range the tools show (``ros2 param describe``): a missing side is the type's
    # largest finite value, so ``> 0`` reads 0 .. 1.8e308 and "any finite value" -1.8e308 .. 1.8e308.
    # Descriptor ranges are inclusive; strict bounds are enforced by our own validation.
    if annotation is float:
        desc.floating_point_range = [FloatingPointRange(
            from_value=-FLOAT_LIMIT if lo is None else float(lo), to_value=FLOAT_LIMIT if hi is None else float(hi))]
    elif annotation is int:
        desc.integer_range = [IntegerRange(from_value=INT_MIN if lo is None else int(lo),
                                           to_value=INT_MAX if hi is None else int(hi), step=1)]
    if meta.get("choices") is not None:
        desc.additional_constraints = "one of: " + ", ".join(str(c) for c in meta["choices"])
    return desc


def declare_value(node, name: str, default: Any, description: str, *, read_only: bool = False) -> Any:
    """Declare one plain parameter; a wrongly typed override becomes a one-line ConfigError."""
    annotation = type(default) if not isinstance(default, (list, tuple)) else tuple[type(default[0])]
    desc = _descriptor(name, annotation, {"description": description}, read_only)
    try:
        return node.declare_parameter(name, default, desc).value
    except Exception as err:  # rclpy raises several parameter exception types
        raise ConfigError(f"parameter {name}: {err}".splitlines()[0]) from None


def declare_config(node, prefix: str, instance: Any, *, read_only: bool = True) -> None:
    """Declare every field of ``instance`` as ``<prefix>.<field>``, defaulting to its current value."""
    values = flatten(to_mapping(instance))
    for name, (annotation, meta) in _leaf_fields(type(instance)).items():
        full = f"{prefix}.{name}" if prefix else name
        value = values[name]
        if isinstance(value, list):
            if not value:
                raise ConfigError(f"{full} is an empty list, which ROS parameters cannot type; give a value")
        try:
            node.declare_parameter(full, value, _descriptor(full, annotation, meta, read_only))
        except Exception as err:
            override = (getattr(node, "_parameter_overrides", None) or {}).get(full)
            if override is not None and type(override.value) in (int, float):
                # rclpy refused it by the descriptor's range: say it as our own check does
                check_number(full, float(override.value), meta)
            raise ConfigError(
                f"parameter {full}: {str(err).splitlines()[0]}; accepted: {describe_range(meta)}"
            ) from None


def config_from_node(node, prefix: str, cls: type) -> Any:
    """Read back the parameters declared by :func:`declare_config` and build ``cls`` strictly."""
    flat = {}
    for name in _leaf_fields(cls):
        full = f"{prefix}.{name}" if prefix else name
        value = node.get_parameter(full).value
        flat[name] = list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else value
    try:
        return from_mapping(cls, unflatten(flat))
    except ConfigError as err:
        raise ConfigError(f"parameter {prefix}.{err}" if prefix and not str(err).startswith("unknown")
                          else str(err)) from None


def refuse_undeclared_overrides(node) -> None:
    """Refuse a parameter given on the command line or in a parameter file that the node never declared.

    rclpy's default (``allow_undeclared_parameters=False``) silently ignores
    such an override, so a misspelt name (``amplitud_g:=3``) would run with
    the default. Call this at the end of a node's constructor, once it has
    declared everything: the first unknown name is one :class:`ConfigError`
    naming the closest declared name.
    """
    import difflib

    declared = set(node._parameters)
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(name for name in overrides
                     if name not in declared and not name.startswith(_ROS_OWN_PREFIXES))
    if unknown:
        name = unknown[0]
        match = difflib.get_close_matches(name, sorted(declared), n=1, cutoff=0.6)
        hint = f"; did you mean {match[0]}?" if match else f"; {node.get_name()} declares: " + ", ".join(
            sorted(n for n in declared if n != "use_sim_time"))[:300]
        raise ConfigError(f"unknown parameter {name} for {node.get_name()}{hint}")
