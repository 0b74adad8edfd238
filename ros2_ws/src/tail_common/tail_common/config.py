"""Typed, validated configuration built from YAML in one place.

Every configuration of the testbed (plant model, rig, excitation program,
controllers, identification) is a frozen dataclass whose fields carry their
unit, description and accepted range in ``dataclasses.field`` metadata.
:func:`from_mapping` builds one from a (nested) mapping strictly: an unknown
key, a missing key, a value of the wrong type or out of range raises
:class:`ConfigError` with a one-line message that names the field, the value,
the accepted range and the source file.

Files use the ROS 2 parameter-file layout (``/**: ros__parameters: ...``) so
the same file works as ``--ros-args --params-file`` for a node and as a
document for the offline tools; a plain mapping without that wrapper is also
accepted.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import typing
from typing import Any, Mapping

import yaml

from .errors import ConfigError
from .files import load_yaml_file

__all__ = [
    "param",
    "from_mapping",
    "to_mapping",
    "flatten",
    "unflatten",
    "load_document",
    "write_document",
    "validate",
    "describe_range",
]


def param(
    default: Any = dataclasses.MISSING,
    *,
    description: str,
    unit: str = "",
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple | None = None,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with its unit, description and accepted range."""
    metadata = {
        "description": description,
        "unit": unit,
        "gt": gt,
        "ge": ge,
        "lt": lt,
        "le": le,
        "choices": choices,
    }
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def describe_range(meta: Mapping[str, Any]) -> str:
    """Human-readable accepted range of a field, e.g. ``'> 0 Hz'``."""
    parts = []
    if meta.get("choices") is not None:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    for key, symbol in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(key) is not None:
            parts.append(f"{symbol} {meta[key]:g}")
    text = " and ".join(parts) if parts else "any finite value"
    if meta.get("unit"):
        text += f" ({meta['unit']})"
    return text


def check_number(name: str, value: float, meta: Mapping[str, Any]) -> None:
    """A one-line :class:`ConfigError` if ``value`` is not finite or outside the field's range ``meta``."""
    if not math.isfinite(value):
        raise ConfigError(f"{name} = {value!r} is not finite; accepted: {describe_range(meta)}")
    bad = (
        (meta.get("gt") is not None and not value > meta["gt"])
        or (meta.get("ge") is not None and not value >= meta["ge"])
        or (meta.get("lt") is not None and not value < meta["lt"])
        or (meta.get("le") is not None and not value <= meta["le"])
    )
    if bad:
        raise ConfigError(f"{name} = {value!r} is out of range; accepted: {describe_range(meta)}")


def _coerce(name: str, value: Any, annotation: Any, meta: Mapping[str, Any]) -> Any:
    """Convert a YAML scalar to the field's type, refusing lossy or ambiguous values."""
    origin = typing.get_origin(annotation)
    if dataclasses.is_dataclass(annotation):
        if isinstance(value, annotation):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{name} must be a mapping of {annotation.__name__} fields, got {value!r}")
        return from_mapping(annotation, value, where=name)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name} = {value!r} must be a number; accepted: {describe_range(meta)}")
        value = float(value)
        check_number(name, value, meta)
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(f"{name} = {value!r} must be an integer; accepted: {describe_range(meta)}")
        check_number(name, value, meta)
        return int(value)
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} = {value!r} must be true or false")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name} = {value!r} must be a string; accepted: {describe_range(meta)}")
        if meta.get("choices") is not None and value not in meta["choices"]:
            raise ConfigError(f"{name} = {value!r} is not accepted; accepted: {describe_range(meta)}")
        return value
    if origin is tuple:
        (item_type, *_rest) = typing.get_args(annotation)
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name} = {value!r} must be a list")
        return tuple(_coerce(f"{name}[{i}]", item, item_type, meta) for i, item in enumerate(value))
    raise TypeError(f"unsupported config annotation {annotation!r} for {name}")


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def validate(instance: Any, where: str = "") -> None:
    """Check every field of a config dataclass against its declared type and range.

    Called from the ``__post_init__`` of config classes so that an instance
    built in code is held to the same rules as one loaded from a file.
    """
    types = _field_types(type(instance))
    for f in dataclasses.fields(instance):
        name = f"{where}.{f.name}" if where else f.name
        coerced = _coerce(name, getattr(instance, f.name), types[f.name], f.metadata)
        if coerced is not getattr(instance, f.name):
            object.__setattr__(instance, f.name, coerced)


def from_mapping(cls: type, data: Mapping[str, Any], *, where: str = "", require_all: bool = True) -> Any:
    """Build config dataclass ``cls`` from ``data``, strictly.

    Parameters
    ----------
    cls : dataclass type
    data : mapping of field name to value (nested mappings for nested configs)
    where : dotted prefix used in error messages
    require_all : if True (files written by people or tools), every field must
        be present even when it has a default; if False, defaults fill in.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where or cls.__name__} must be a mapping, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        prefix = f"{where}." if where else ""
        raise ConfigError(
            f"unknown field {prefix}{unknown[0]}; accepted fields: {', '.join(sorted(fields))}"
        )
    types = _field_types(cls)
    kwargs = {}
    for name, f in fields.items():
        full = f"{where}.{name}" if where else name
        if name not in data:
            has_default = f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            if require_all or not has_default:
                raise ConfigError(
                    f"missing field {full}; add it ({f.metadata.get('description', '')}, "
                    f"accepted: {describe_range(f.metadata)})"
                )
            continue
        value = data[name]
        if dataclasses.is_dataclass(types[name]) and isinstance(value, Mapping):
            kwargs[name] = from_mapping(types[name], value, where=full, require_all=require_all)
        else:
            kwargs[name] = _coerce(full, value, types[name], f.metadata)
    try:
        return cls(**kwargs)
    except ConfigError as err:
        if where and not str(err).startswith(where):
            raise ConfigError(f"{where}: {err}") from None
        raise


def to_mapping(instance: Any) -> dict[str, Any]:
    """Nested plain mapping (lists for tuples) of a config dataclass, for YAML."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(instance):
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = to_mapping(value)
        elif isinstance(value, tuple):
            out[f.name] = [to_mapping(v) if dataclasses.is_dataclass(v) else v for v in value]
        else:
            out[f.name] = value
    return out


def flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{'a': {'b': 1}}`` -> ``{'a.b': 1}``, the way rcl flattens parameter files."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`flatten`."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def load_document(path: str | pathlib.Path) -> dict[str, Any]:
    """Read a YAML configuration file and return its parameter mapping.

    Accepts the ROS 2 parameter-file layout (one node key, typically ``/**``,
    holding ``ros__parameters``), whose keys may also be dotted (flattened),
    or a plain mapping.
    """
    path = pathlib.Path(path)
    doc = load_yaml_file(path, "configuration file")
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{path} must hold a YAML mapping, got {type(doc).__name__}")
    if len(doc) == 1:
        (only,) = doc.values()
        if isinstance(only, Mapping) and "ros__parameters" in only:
            doc = only["ros__parameters"]
            if not isinstance(doc, Mapping):
                raise ConfigError(f"{path}: ros__parameters must be a mapping")
    # Dotted keys (as ROS tools write them) are equivalent to nesting.
    return unflatten(flatten(doc))


def write_document(path: str | pathlib.Path, mapping: Mapping[str, Any], header: str = "") -> None:
    """Write ``mapping`` as a ROS 2 parameter file (``/**: ros__parameters:``)."""
    text = yaml.safe_dump({"/**": {"ros__parameters": dict(mapping)}}, sort_keys=False)
    if header:
        text = "".join(f"# {line}\n" for line in header.splitlines()) + text
    pathlib.Path(path).write_text(text)
