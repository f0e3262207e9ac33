"""A short-lived node for one ``ros2`` command, graph queries, discovery waits and QoS choice.

ros2cli's verbs either ask its daemon or start a ``DirectNode`` that spins for ``--spin-time``
(0.5 s) so discovery can happen. There is no daemon here, so every command starts a hidden node
(``_ros2cli_<pid>``) on a Context of its own. Verbs that list the whole graph spin for the spin
time, as ros2cli does without its daemon; verbs that look for one topic, node or service wait on
that condition and return as soon as it holds (at most ``--spin-time``, default 5 s), so they
are both quick and robust on a loaded machine.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import rclpy
import rclpy.qos
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSPresetProfiles, QoSProfile, QoSReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rclpy.validate_full_topic_name import validate_full_topic_name

from avgen_ros2cli.api.messages import get_message
from avgen_ros2cli.api.options import LIST_SPIN_TIME

NODE_NAME_PREFIX = "_ros2cli"
HIDDEN_NODE_PREFIX = "_"
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"  # what rmw reports before a node's graph information arrives
STEP = 0.05  # spin granularity: how quickly a wait notices its condition (and Ctrl-C)


class NodeName(NamedTuple):
    name: str
    namespace: str
    full_name: str


def absolute_name(name: str) -> str:
    return name if name.startswith("/") else "/" + name


class CliNode:
    """The command's own node and executor on a private Context (closed on exit)."""

    def __init__(self, args: argparse.Namespace | None = None, node_name: str | None = None) -> None:
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        use_sim_time = bool(getattr(args, "use_sim_time", False))
        self.node = Node(
            node_name or f"{NODE_NAME_PREFIX}_{os.getpid()}",
            context=self.context,
            start_parameter_services=False,
            parameter_overrides=[Parameter("use_sim_time", value=use_sim_time)],
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.started = time.monotonic()

    def __enter__(self) -> CliNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
        self.context.try_shutdown()

    # -- spinning ---------------------------------------------------------------------------

    def spin_once(self, timeout: float = STEP) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def spin_for(self, seconds: float) -> None:
        """Spin for a bounded time (ros2cli's discovery spin time for whole-graph listings)."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            self.spin_once(min(STEP, left))

    def settle(self, seconds: float = LIST_SPIN_TIME) -> None:
        """Spin until ``seconds`` have passed since the node started (ros2cli's spin time).

        Used after a lookup succeeded: the other endpoints of the same topic or node are
        discovered at about the same time, and this gives them the time ros2cli would.
        """
        self.spin_for(self.started + seconds - time.monotonic())

    def spin_until(self, condition: Callable[[], bool], timeout: float | None) -> bool:
        """Spin until ``condition()`` holds (True) or ``timeout`` s pass (False); None: no limit."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not condition():
            if deadline is not None and time.monotonic() >= deadline:
                return condition()
            self.spin_once()
        return True

    # -- graph ------------------------------------------------------------------------------

    def expand_topic(self, topic: str) -> str:
        """The fully qualified topic name, or RuntimeError with rclpy's reason (as ros2cli)."""
        try:
            expanded = expand_topic_name(topic, self.node.get_name(), self.node.get_namespace())
            validate_full_topic_name(expanded)
        except Exception as exc:  # ValueError or InvalidTopicNameException
            raise RuntimeError(str(exc)) from None
        return expanded

    def topic_names_and_types(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        found = self.node.get_topic_names_and_types()
        return sorted((n, t) for n, t in found if include_hidden or not topic_or_service_is_hidden(n))

    def topic_types(self, topic: str) -> list[str] | None:
        for name, types in self.node.get_topic_names_and_types():
            if name == topic:
                return types
        return None

    def wait_for_topic(self, topic: str, timeout: float) -> list[str] | None:
        """The topic's types once it is discovered, or None after ``timeout`` s."""
        types: list[str] | None = None

        def found() -> bool:
            nonlocal types
            types = self.topic_types(topic)
            return types is not None

        self.spin_until(found, timeout)
        return types

    def wait_for_endpoint_names(self, topic: str, timeout: float) -> bool:
        """Wait until every publisher and subscription of ``topic`` has its node's name (rmw
        reports ``_NODE_NAME_UNKNOWN_`` until the node's graph information has arrived)."""

        def named() -> bool:
            infos = [*self.node.get_publishers_info_by_topic(topic), *self.node.get_subscriptions_info_by_topic(topic)]
            return all(i.node_name != UNKNOWN_NODE_NAME for i in infos)

        return self.spin_until(named, timeout)

    def node_names(self, include_hidden: bool = False) -> list[NodeName]:
        names = []
        for name, namespace in self.node.get_node_names_and_namespaces():
            if not include_hidden and (not name or name.startswith(HIDDEN_NODE_PREFIX)):
                continue
            names.append(NodeName(name, namespace, namespace + ("" if namespace.endswith("/") else "/") + name))
        return names

    def wait_for_node(self, full_name: str, timeout: float, include_hidden: bool = True) -> list[NodeName]:
        """Every discovered node called ``full_name`` (empty after ``timeout`` s without one)."""
        matches: list[NodeName] = []

        def found() -> bool:
            nonlocal matches
            matches = [n for n in self.node_names(include_hidden) if n.full_name == full_name]
            return bool(matches)

        self.spin_until(found, timeout)
        return matches

    def service_names(self) -> set[str]:
        return {name for name, _ in self.node.get_service_names_and_types()}

    def call(self, srv_type: Any, service: str, request: Any, timeout: float) -> Any:
        """One service call; RuntimeError in ros2cli's words when it is unavailable or fails."""
        client = self.node.create_client(srv_type, service)
        try:
            if not self.spin_until(client.service_is_ready, timeout):
                raise RuntimeError("Wait for service timed out")
            future = client.call_async(request)
            if not self.spin_until(future.done, timeout):
                raise RuntimeError(f"Exception while calling service '{service}': no response within {timeout:g} s")
            if future.exception() is not None:
                raise RuntimeError(f"Exception while calling service '{service}': {future.exception()}")
            return future.result()
        finally:
            self.node.destroy_client(client)


# -- QoS ----------------------------------------------------------------------------------------


def _overrides_given(args: argparse.Namespace) -> bool:
    keys = ("reliability", "durability", "depth", "history", "liveliness", "liveliness_lease_duration_seconds")
    return any(getattr(args, f"qos_{k}", None) is not None for k in keys)


def qos_from_args(args: argparse.Namespace) -> QoSProfile:
    """The ``--qos-profile`` preset with the explicit ``--qos-*`` overrides applied."""
    profile = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    if args.qos_history:
        profile.history = rclpy.qos.QoSHistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_durability:
        profile.durability = QoSDurabilityPolicy.get_from_short_key(args.qos_durability)
    if args.qos_reliability:
        profile.reliability = QoSReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_liveliness:
        profile.liveliness = rclpy.qos.QoSLivelinessPolicy.get_from_short_key(args.qos_liveliness)
    lease = args.qos_liveliness_lease_duration_seconds
    if lease is not None and lease >= 0:
        profile.liveliness_lease_duration = Duration(seconds=lease)
    if args.qos_depth is not None and args.qos_depth >= 0:
        profile.depth = args.qos_depth
    elif profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 0:
        profile.depth = 1
    return profile


def choose_subscription_qos(cli: CliNode, topic: str, args: argparse.Namespace) -> QoSProfile:
    """The subscription QoS ros2cli's ``echo`` uses.

    Explicit ``--qos-*`` options win. Otherwise the preset, made reliable only when every
    discovered publisher is reliable and transient local only when every one is (so the
    subscription matches all of them and still gets latched messages).
    """
    if _overrides_given(args):
        return qos_from_args(args)
    profile = QoSPresetProfiles.get_from_short_key(args.qos_profile)
    publishers = cli.node.get_publishers_info_by_topic(topic)
    if not publishers:
        return profile
    reliable = sum(p.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE for p in publishers)
    latched = sum(p.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    if reliable == len(publishers):
        profile.reliability = QoSReliabilityPolicy.RELIABLE
    else:
        if reliable:
            print(
                "Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. Falling back to "
                "QoSReliabilityPolicy.BEST_EFFORT as it will connect to all publishers"
            )
        profile.reliability = QoSReliabilityPolicy.BEST_EFFORT
    if latched == len(publishers):
        profile.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    else:
        if latched:
            print(
                "Some, but not all, publishers are offering QoSDurabilityPolicy.TRANSIENT_LOCAL. Falling back "
                "to QoSDurabilityPolicy.VOLATILE as it will connect to all publishers"
            )
        profile.durability = QoSDurabilityPolicy.VOLATILE
    return profile


def resolve_topic_type(cli: CliNode, topic: str, timeout: float) -> type | None:
    """The message class of a discovered topic (None if it is not discovered within ``timeout``).

    RuntimeError, in ros2cli's words, when the topic has several types or an unknown one.
    """
    types = cli.wait_for_topic(topic, timeout)
    if types is None:
        return None
    if len(types) > 1:
        raise RuntimeError(f"Cannot echo topic '{topic}', as it contains more than one type: [{', '.join(types)}]")
    try:
        return get_message(types[0])
    except (AttributeError, ModuleNotFoundError, ValueError):
        raise RuntimeError(f"The message type '{types[0]}' is invalid") from None
