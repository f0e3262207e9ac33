"""One configuration system for training and nodes: frozen dataclasses, read from YAML.

Every core module takes a frozen dataclass (``OccupancyConfig``, ``AcousticConfig``, ...).
Training configs are YAML files whose sections map onto those dataclasses; nodes declare one ROS
parameter per field (``ros_params``) with the dataclass default, so a node's YAML parameter file
and a training YAML use the same names and the same checks. Validation fails early, naming the
key that is wrong.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from avgen_common.errors import AvgenError

T = TypeVar("T")


class ConfigError(AvgenError):
    """A configuration file or value is invalid; the message names the key."""


def _check(value: Any, hint: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is typing.Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for option in (a for a in args if a is not type(None)):
            try:
                return _check(value, option, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{key}: invalid value {value!r}")
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value, key)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {type(value).__name__} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        return tuple(_check(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {type(value).__name__} {value!r}")
        return [_check(v, args[0], f"{key}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {type(value).__name__}")
        return dict(value)
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{key}: must be one of {', '.join(map(repr, args))}, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    return value


def from_dict(cls: type[T], data: Any, prefix: str = "") -> T:
    """Build dataclass ``cls`` from a mapping; unknown keys and wrong types raise ConfigError."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix or cls.__name__}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown key '{where}{unknown[0]}' (known: {', '.join(sorted(fields))})")
    values = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        values[name] = _check(value, hints[name], key)
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix or cls.__name__}: {exc}") from None


def to_dict(obj: Any) -> Any:
    """Dataclasses (nested) -> plain dicts / lists, for YAML and checkpoints."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def load_yaml(path: str | Path) -> dict:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a config file must be a mapping")
    return data


def flat_fields(cls: type) -> dict[str, tuple[Any, Any]]:
    """``{"a.b": (default, type hint)}`` of scalar and list fields, nested dataclasses flattened:
    the ROS parameters of a dataclass."""
    out: dict[str, tuple[Any, Any]] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        default = (
            f.default
            if f.default is not dataclasses.MISSING
            else (f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        )
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            for k, v in flat_fields(hint).items():
                out[f"{f.name}.{k}"] = v
        else:
            out[f.name] = (default, hint)
    return out


def field_docs(cls: type) -> dict[str, str]:
    """``{"a.b": text}``: what each field of a config dataclass means, from the comment on its line
    or the comment lines right above it in the source (the dataclasses document their fields that
    way), nested dataclasses flattened as :func:`flat_fields` does. The ROS parameter descriptions
    come from here, so ``--help`` and ``ros2 param describe`` say what the source says."""
    import inspect

    try:
        lines = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        lines = []
    docs: dict[str, str] = {}
    above: list[str] = []
    for line in lines[1:]:
        text = line.strip()
        if text.startswith("#"):
            above.append(text.lstrip("#").strip())
            continue
        name, colon, rest = text.partition(":")
        if colon and name.isidentifier() and not text.startswith(("def ", "class ", "@")):
            _, hash_, comment = rest.partition("  #")
            parts = [*above, comment.strip()] if hash_ else above
            if parts:
                docs[name] = " ".join(p for p in parts if p)
        above = []
    hints = typing.get_type_hints(cls)
    out: dict[str, str] = {}
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            for k, v in field_docs(hints[f.name]).items():
                out[f"{f.name}.{k}"] = v
        elif f.name in docs:
            out[f.name] = docs[f.name]
    return out


def replace_fields(obj: T, changes: dict[str, Any], prefix: str = "") -> T:
    """A copy of config dataclass ``obj`` with the flat ``changes`` (``{"a.b": value}``, the names
    of :func:`flat_fields`) applied, checked as :func:`from_dict` checks a config file: a wrong
    type, an unknown key or a value the dataclass refuses raises ConfigError naming the key."""
    cls = type(obj)
    values = flat_values(obj)
    unknown = sorted(set(changes) - set(values))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown key '{where}{unknown[0]}'")
    values.update(changes)
    return from_dict(cls, unflatten(values), prefix)


def flat_values(obj: Any) -> dict[str, Any]:
    """``{"a.b": value}`` of a config dataclass, named as :func:`flat_fields` names its fields."""
    return {name: _flat_value(obj, name) for name in flat_fields(type(obj))}


def _flat_value(obj: Any, name: str) -> Any:
    for part in name.split("."):
        obj = getattr(obj, part)
    return list(obj) if isinstance(obj, tuple) else obj


def unflatten(flat: dict[str, Any]) -> dict:
    out: dict = {}
    for key, value in flat.items():
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return out
