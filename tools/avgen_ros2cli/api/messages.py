"""Message classes from type names, and messages to / from YAML, dictionaries and CSV.

rosidl_runtime_py is not among the PyPI ROS wheels, so this implements the part of it that
``ros2 topic`` needs (``get_message``, ``message_to_yaml``, ``message_to_csv``,
``set_message_fields``) with the same output and rules: fields in definition order, arrays and
strings truncated after ``truncate_length`` elements with ``'...'``, ``--no-arr`` / ``--no-str``
placeholders, ``header: auto`` and ``stamp: now`` expansion.
"""

from __future__ import annotations

import array
import importlib
import sys
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
import yaml
from rosidl_parser import definition

StampSetter = Callable[[Any], None]


class SetFieldError(Exception):
    """A value could not be written into a message field (the message names the field path)."""


def _is_message_class(obj: Any) -> bool:
    return isinstance(obj, type) and hasattr(obj, "get_fields_and_field_types") and hasattr(obj, "SLOT_TYPES")


def get_message(identifier: str) -> type:
    """The message class of ``pkg/msg/Name`` (or ``pkg/Name``).

    Raises ValueError, ModuleNotFoundError or AttributeError for names that are malformed, name
    no interface package, or no message in it, as rosidl_runtime_py's ``get_message`` does.
    """
    parts = identifier.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != "msg":
        raise ValueError(f"Expected the full name of a message, got '{identifier}'")
    module = importlib.import_module(f"{parts[0]}.{parts[1]}")
    cls = getattr(module, parts[2])
    if not _is_message_class(cls):
        raise AttributeError(f"'{identifier}' is not a message")
    return cls


def slot_types(msg: Any) -> OrderedDict[str, Any]:
    """Field name -> rosidl_parser type, in definition order."""
    return OrderedDict(zip(msg.get_fields_and_field_types().keys(), msg.SLOT_TYPES, strict=True))


def _type_name(value_type: Any) -> str:
    if isinstance(value_type, definition.BasicType):
        return value_type.typename
    if isinstance(value_type, definition.AbstractString):
        return "string"
    if isinstance(value_type, definition.AbstractWString):
        return "wstring"
    if isinstance(value_type, definition.NamespacedType):
        return "/".join(value_type.namespaced_name())
    if isinstance(value_type, definition.NamedType):
        return value_type.name
    return "unknown"


def _array_placeholder(value: Any, field_type: Any) -> str:
    """What ``--no-arr`` prints instead of an array's elements (ros2cli's wording)."""
    name = _type_name(field_type.value_type)
    if isinstance(field_type, definition.Array):
        return f"<array type: {name}[{field_type.size}]>"
    if isinstance(field_type, definition.BoundedSequence):
        return f"<sequence type: {name}[{field_type.maximum_size}], length: {len(value)}>"
    if isinstance(field_type, definition.UnboundedSequence):
        return f"<sequence type: {name}, length: {len(value)}>"
    return "unknown"


def _string_placeholder(value: str) -> str:
    return f"<string length: <{len(value)}>>"


def _plain(value: Any, field_type: Any, truncate_length: int | None, no_arr: bool, no_str: bool) -> Any:
    """A field value as plain Python data (what the YAML and CSV printers walk over)."""
    if isinstance(value, bytes):
        cut = truncate_length is not None and len(value) > truncate_length
        return "".join(chr(c) for c in (value[:truncate_length] if cut else value)) + ("..." if cut else "")
    if isinstance(value, str):
        if no_str:
            return _string_placeholder(value)
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + "..."
        return value
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        if no_arr and field_type is not None:
            return _array_placeholder(value, field_type)
        element_type = getattr(field_type, "value_type", None)
        cut = truncate_length is not None and len(value) > truncate_length
        items = [
            _plain(v, element_type, truncate_length, no_arr, no_str) for v in value[: truncate_length if cut else None]
        ]
        if cut:
            items.append("...")
        return items
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (bool, int, float)):
        return value
    return message_to_ordereddict(value, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)


def message_to_ordereddict(
    msg: Any, *, truncate_length: int | None = None, no_arr: bool = False, no_str: bool = False
) -> OrderedDict[str, Any]:
    """The message as an OrderedDict of plain values, fields in definition order."""
    return OrderedDict(
        (name, _plain(getattr(msg, name), field_type, truncate_length, no_arr, no_str))
        for name, field_type in slot_types(msg).items()
    )


class _Dumper(yaml.SafeDumper):
    """Safe YAML that keeps field order (so the output always parses back with safe_load)."""


def _represent_ordered(dumper: yaml.SafeDumper, data: OrderedDict) -> yaml.MappingNode:
    return dumper.represent_mapping("tag:yaml.org,2002:map", list(data.items()))


_Dumper.add_representer(OrderedDict, _represent_ordered)


def dump_yaml(data: Any, flow_style: bool = False) -> str:
    """YAML as ros2cli writes it: block style, no line wrapping, unicode kept."""
    return yaml.dump(data, Dumper=_Dumper, allow_unicode=True, width=sys.maxsize, default_flow_style=flow_style)


def message_to_yaml(
    msg: Any,
    *,
    truncate_length: int | None = None,
    no_arr: bool = False,
    no_str: bool = False,
    flow_style: bool = False,
) -> str:
    """The message as a YAML document (``ros2 topic echo``'s format)."""
    return dump_yaml(
        message_to_ordereddict(msg, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str), flow_style
    )


def message_to_csv(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False, no_str: bool = False) -> str:
    """All leaf values of the message, depth first, separated by commas (``echo --csv``)."""

    def leaf(value: Any, field_type: Any) -> str:
        if isinstance(value, (list, tuple, array.array, np.ndarray)):
            if no_arr and field_type is not None:
                return _array_placeholder(value, field_type)
            out = []
            for i, v in enumerate(value):
                if truncate_length is not None and i >= truncate_length:
                    out.append("...")
                    break
                out.append(leaf(v, None))
            return ",".join(out)
        if isinstance(value, str) and no_str:
            return _string_placeholder(value)
        if isinstance(value, (str, bytes)):
            if truncate_length is not None and len(value) > truncate_length:
                value = value[:truncate_length] + (b"..." if isinstance(value, bytes) else "...")
            return str(value)
        if isinstance(value, (bool, int, float, np.generic)):
            return str(value)
        return message_to_csv(value, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)

    return ",".join(leaf(getattr(msg, name), field_type) for name, field_type in slot_types(msg).items())


def new_message(cls: type) -> Any:
    """An instance whose generated setters check types, ranges and array lengths.

    Without the check a wrong value is only noticed while the message is serialized, where it
    aborts the process (e.g. 3 values for a ``bool[81]``); with it, the setter raises.
    """
    try:
        return cls(check_fields=True)
    except TypeError:  # generated before the check_fields option existed
        return cls()


def _is_type(field_type: Any, *namespaced: str) -> bool:
    return isinstance(field_type, definition.NamespacedType) and "/".join(field_type.namespaced_name()) in namespaced


def _import_namespaced(field_type: Any) -> type:
    names = field_type.namespaced_name()
    return getattr(importlib.import_module(".".join(names[:-1])), names[-1])


def set_message_fields(
    msg: Any, values: Any, expand_header_auto: bool = False, expand_time_now: bool = False
) -> list[StampSetter]:
    """Write a dictionary (as parsed from YAML) into ``msg``, recursively.

    Returns setters for the ``header: auto`` / ``stamp: now`` fields, so a publisher can stamp
    every message it sends with the current time. Raises SetFieldError naming the field.
    """
    stamps: list[StampSetter] = []
    _set_fields(msg, values, "", stamps, expand_header_auto, expand_time_now)
    return stamps


def _set_fields(msg: Any, values: Any, path: str, stamps: list[StampSetter], auto: bool, now: bool) -> None:
    if not isinstance(values, dict):
        raise SetFieldError(
            f"Value '{values}' is expected to be a dictionary but is a {type(values).__name__}"
            + (f" (field '{path[:-1]}')" if path else "")
        )
    types = slot_types(msg)
    for name, value in values.items():
        where = f"{path}{name}"
        if name not in types:
            raise SetFieldError(f"'{type(msg).__name__}' object has no attribute '{where}'")
        field_type = types[name]
        try:
            _set_field(msg, name, field_type, value, f"{where}.", stamps, auto, now)
        except SetFieldError:
            raise
        except Exception as exc:  # the generated setters assert types and ranges
            detail = str(exc) or type(exc).__name__
            raise SetFieldError(f"field '{where}': {detail}") from None


def _set_field(
    msg: Any, name: str, field_type: Any, value: Any, path: str, stamps: list[StampSetter], auto: bool, now: bool
) -> None:
    current = getattr(msg, name)
    if isinstance(field_type, definition.NamespacedType):
        if auto and value == "auto" and _is_type(field_type, "std_msgs/msg/Header"):
            header = new_message(type(current))
            setattr(msg, name, header)
            stamps.append(lambda stamp, header=header: setattr(header, "stamp", stamp))
            return
        if now and value == "now" and _is_type(field_type, "builtin_interfaces/msg/Time"):
            stamps.append(lambda stamp, msg=msg, name=name: setattr(msg, name, stamp))
            return
        sub = new_message(type(current))
        _set_fields(sub, value, path, stamps, auto, now)
        setattr(msg, name, sub)
        return
    if isinstance(field_type, definition.AbstractNestedType):
        if not isinstance(value, (list, tuple)):
            raise SetFieldError(f"field '{path[:-1]}': expected a list, got {type(value).__name__}")
        element = field_type.value_type
        if isinstance(element, definition.NamespacedType):
            cls = _import_namespaced(element)
            items = []
            for i, item in enumerate(value):
                sub = new_message(cls)
                _set_fields(sub, item, f"{path[:-1]}[{i}].", stamps, auto, now)
                items.append(sub)
            setattr(msg, name, items)
        elif isinstance(current, array.array):
            setattr(msg, name, array.array(current.typecode, value))
        elif isinstance(current, np.ndarray):
            setattr(msg, name, np.array(value, dtype=current.dtype))
        else:
            setattr(msg, name, list(value))
        return
    if type(value) is not type(current) and not isinstance(current, bytes):
        value = type(current)(value)  # YAML `x: 1` for a float field, `data: 5` for a string
    setattr(msg, name, value)
