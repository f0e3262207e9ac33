"""ROS parameters from config dataclasses: one parameter per field, declared up front with the
dataclass default, read back into the dataclass (same names as the training YAML).

:func:`watch_config` lets ``ros2 param set`` change such a config while the node runs: the new
value goes through the same dataclass checks as at start-up (a bad one is refused with their
reason, which ``ros2 param set`` prints as ``Setting parameter failed: <reason>``), and the new
config is handed to the node's core. :func:`startup_only` refuses changes to parameters a node
reads once, instead of accepting a value it would never use."""

from __future__ import annotations

import array
import typing
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from avgen_common.config import ConfigError, flat_fields, from_dict, replace_fields, unflatten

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


def _from_ros(value: Any, default: Any) -> Any:
    """A parameter value as the dataclass takes it ("" for an unset optional field is None)."""
    if value == "" and default is None:
        return None
    if isinstance(value, array.array):
        return list(value)
    return value


def declare_config(node: Node, cls: type[T], prefix: str = "", descriptions: dict[str, str] | None = None) -> T:
    """Declare the fields of ``cls`` as parameters ``<prefix>.<field>`` and build it from them."""
    values = {}
    for name, (default, hint) in flat_fields(cls).items():
        full = f"{prefix}.{name}" if prefix else name
        desc = ParameterDescriptor(description=(descriptions or {}).get(name, f"{cls.__name__}.{name}"))
        node.declare_parameter(full, _ros_default(default, hint), desc)
        values[name] = _from_ros(node.get_parameter(full).value, default)
    try:
        return from_dict(cls, unflatten(values), prefix or cls.__name__)
    except ConfigError as exc:
        raise ConfigError(f"parameters of node {node.get_name()}: {exc}") from None


def watch_config(node: Node, prefix: str, current: Callable[[], T], apply: Callable[[T], None]) -> None:
    """Accept run-time changes of the ``<prefix>.*`` parameters of a :func:`declare_config` config.

    ``current()`` is the config in use; a set of parameters is refused (nothing changes) if the
    config with the new values fails the dataclass checks, else ``apply(new_config)`` is called
    once the parameters are set."""
    defaults = {name: default for name, (default, _) in flat_fields(type(current())).items()}

    def changes(params: Iterable[Parameter]) -> dict[str, Any]:
        out = {}
        for p in params:
            head, _, name = p.name.partition(".")
            if head == prefix and name in defaults:
                out[name] = _from_ros(p.value, defaults[name])
        return out

    def check(params: list[Parameter]) -> SetParametersResult:
        new = changes(params)
        if new:
            try:
                replace_fields(current(), new, prefix)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def commit(params: list[Parameter]) -> None:
        new = changes(params)
        if new:
            apply(replace_fields(current(), new, prefix))

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(commit)


def watch_parameter(
    node: Node, name: str, apply: Callable[[Any], None], check: Callable[[Any], str | None] | None = None
) -> None:
    """Accept run-time changes of one plain parameter: ``check(value)`` returns why a value is
    refused (None: accepted); ``apply(value)`` once it is set."""

    def on_set(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            why = check(p.value) if check is not None and p.name == name else None
            if why:
                return SetParametersResult(successful=False, reason=f"{name}: {why}")
        return SetParametersResult(successful=True)

    def post(params: list[Parameter]) -> None:
        for p in params:
            if p.name == name:
                apply(p.value)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post)


def startup_only(node: Node, names: Iterable[str]) -> None:
    """Refuse run-time changes of parameters the node reads only at start-up."""
    fixed = set(names)
    prefixes = tuple(n[:-1] for n in fixed if n.endswith("*"))

    def check(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name in fixed or (prefixes and p.name.startswith(prefixes)):
                return SetParametersResult(
                    successful=False,
                    reason=f"{p.name} is read at start-up only: restart {node.get_name()} with the new value",
                )
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
