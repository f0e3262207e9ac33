"""ROS parameters from config dataclasses: one parameter per field, declared up front with the
dataclass default, read back into the dataclass (same names as the training YAML)."""

from __future__ import annotations

import typing
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from avgen_sim.config import ConfigError, flat_fields, from_dict, unflatten

T = TypeVar("T")


def _ros_default(default: Any, hint: Any) -> Any:
    if isinstance(default, tuple):
        return list(default)
    if default is None:
        args = typing.get_args(hint)
        if str in args:
            return ""
        if float in args:
            return float("nan")
        if int in args:
            return -1
    return default


def declare_config(node: Node, cls: type[T], prefix: str = "", descriptions: dict[str, str] | None = None) -> T:
    """Declare the fields of ``cls`` as parameters ``<prefix>.<field>`` and build it from them."""
    values = {}
    for name, (default, hint) in flat_fields(cls).items():
        full = f"{prefix}.{name}" if prefix else name
        desc = ParameterDescriptor(description=(descriptions or {}).get(name, f"{cls.__name__}.{name}"))
        node.declare_parameter(full, _ros_default(default, hint), desc)
        value = node.get_parameter(full).value
        if value == "" and default is None:
            value = None
        values[name] = value
    try:
        return from_dict(cls, unflatten(values), prefix or cls.__name__)
    except ConfigError as exc:
        raise ConfigError(f"parameters of node {node.get_name()}: {exc}") from None
