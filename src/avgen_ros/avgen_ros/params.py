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

from lifecycle_msgs.msg import State
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from avgen_common.config import ConfigError, field_docs, flat_fields, from_dict, replace_fields, unflatten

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


def declare_config(
    node: Node, cls: type[T], prefix: str = "", descriptions: dict[str, str] | None = None, read: bool = True
) -> T | None:
    """Declare the fields of ``cls`` as parameters ``<prefix>.<field>``, each described by the
    comment of its field in the source (:func:`field_docs`; ``descriptions`` overrides), and with
    ``read`` build the config from them (lifecycle nodes read in ``configure``: :func:`read_config`)."""
    docs = {**field_docs(cls), **(descriptions or {})}
    for name, (default, hint) in flat_fields(cls).items():
        full = f"{prefix}.{name}" if prefix else name
        desc = ParameterDescriptor(description=docs.get(name, ""))
        node.declare_parameter(full, _ros_default(default, hint), desc)
    return read_config(node, cls, prefix) if read else None


def read_config(node: Node, cls: type[T], prefix: str = "") -> T:
    """The config ``cls`` from the node's current ``<prefix>.*`` parameters, with the dataclass
    checks (a bad value raises ConfigError naming the node and the key)."""
    values = {}
    for name, (default, _) in flat_fields(cls).items():
        full = f"{prefix}.{name}" if prefix else name
        values[name] = _from_ros(node.get_parameter(full).value, default)
    try:
        return from_dict(cls, unflatten(values), prefix or cls.__name__)
    except ConfigError as exc:
        raise ConfigError(f"parameters of node {node.get_name()}: {exc}") from None


def declare_frame_and_sync(node: Node) -> None:
    """The parameters every map-building and planning node shares: its output frame and the
    pose pairing of :mod:`avgen_perception.sync`."""
    node.declare_parameter("frame_id", "odom", ParameterDescriptor(description="frame of the published maps (REP-105)"))
    node.declare_parameter(
        "sync.tolerance",
        0.02,
        ParameterDescriptor(
            description="seconds: the largest stamp difference of data and the odometry pose it pairs with"
        ),
    )
    node.declare_parameter(
        "sync.max_jump",
        2.0,
        ParameterDescriptor(description="metres: an odometry jump this large between steps starts anew"),
    )


def read_frame_and_sync(node: Node) -> tuple[str, float, float]:
    """(frame_id, sync.tolerance, sync.max_jump), checked."""
    frame = str(node.get_parameter("frame_id").value)
    tolerance = float(node.get_parameter("sync.tolerance").value)
    max_jump = float(node.get_parameter("sync.max_jump").value)
    if not frame:
        raise ConfigError(f"parameters of node {node.get_name()}: frame_id must not be empty")
    if tolerance < 0 or max_jump <= 0:
        raise ConfigError(
            f"parameters of node {node.get_name()}: sync.tolerance must be >= 0 and sync.max_jump > 0, "
            f"got {tolerance} and {max_jump}"
        )
    return frame, tolerance, max_jump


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
    """Refuse run-time changes of parameters the node reads only when it is configured, instead of
    accepting a value it would not use; a lifecycle node that is unconfigured takes them (they
    apply at its next configure)."""
    fixed = set(names)
    prefixes = tuple(n[:-1] for n in fixed if n.endswith("*"))

    def check(params: list[Parameter]) -> SetParametersResult:
        if getattr(node, "state_id", None) == State.PRIMARY_STATE_UNCONFIGURED:
            return SetParametersResult(successful=True)
        for p in params:
            if p.name in fixed or (prefixes and p.name.startswith(prefixes)):
                name = node.get_name()
                return SetParametersResult(
                    successful=False,
                    reason=f"{p.name} is read at start-up only (when {name} is configured): restart {name} with the "
                    f"new value, or set it while {name} is unconfigured (ros2 lifecycle set /{name} cleanup)",
                )
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
