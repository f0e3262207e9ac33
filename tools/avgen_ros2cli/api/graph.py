"""A short-lived node for one ``ros2`` command, graph queries, discovery waits and QoS choice.

ros2cli's verbs either ask its daemon or start a ``DirectNode`` that spins for ``--spin-time``
(0.5 s) so discovery can happen. Here the list and info verbs ask the daemon
(``avgen_ros2cli.api.graphview``); the others, and those with ``--no-daemon``, start a hidden
node (``_ros2cli_<pid>``) on a Context of its own. A listing made with it waits until the graph
has settled (``GraphSettler``: the same rule a new daemon follows before its first answer), or
spins exactly ``--spin-time`` when that is given; verbs that look for one topic, node or service
wait on that condition and return as soon as it holds (at most ``--spin-time``, default 5 s), so
they are both quick and robust on a loaded machine.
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
from rclpy.validate_full_topic_name import validate_full_topic_name

from avgen_ros2cli.api.graphview import (
    BY_NODE,
    UNKNOWN_NODE_NAME,
    Endpoint,
    GraphQueries,
    NodeName,  # noqa: F401 - the verbs import it from here
    absolute_name,  # noqa: F401 - the verbs import it from here
)
from avgen_ros2cli.api.messages import get_message
from avgen_ros2cli.api.options import (
    DISCOVERY_HORIZON,
    LIST_SPIN_TIME,
    SETTLE_QUIET,
    SETTLE_STEP,
    SETTLE_TIMEOUT,
    explicit_spin_time,
)

NODE_NAME_PREFIX = "_ros2cli"
STEP = 0.05  # spin granularity: how quickly a wait notices its condition (and Ctrl-C)


class GraphSnapshot(NamedTuple):
    nodes: tuple
    topics: tuple
    services: tuple
    endpoints: tuple  # per topic: (endpoint type, node name, node namespace) of each endpoint

    def unnamed(self) -> int:
        """Endpoints whose node's graph information has not arrived yet."""
        return sum(name == UNKNOWN_NODE_NAME for _, ends in self.endpoints for _, name, _ in ends)


def graph_snapshot(node: Node) -> GraphSnapshot:
    """What a node sees of the graph, comparable between two moments."""
    topics = tuple(sorted((n, tuple(t)) for n, t in node.get_topic_names_and_types()))
    endpoints = []
    for topic, _ in topics:
        infos = [*node.get_publishers_info_by_topic(topic), *node.get_subscriptions_info_by_topic(topic)]
        endpoints.append((topic, tuple(sorted((int(i.endpoint_type), i.node_name, i.node_namespace) for i in infos))))
    return GraphSnapshot(
        nodes=tuple(sorted(node.get_node_names_and_namespaces())),
        topics=topics,
        services=tuple(sorted((n, tuple(t)) for n, t in node.get_service_names_and_types())),
        endpoints=tuple(endpoints),
    )


class GraphSettler:
    """Decides when a new node has discovered the graph: ``DISCOVERY_HORIZON`` s after ``started``
    (the node's creation), nothing changed for ``SETTLE_QUIET`` s and every endpoint has its
    node's name; at most ``SETTLE_TIMEOUT`` s. Call ``step()`` every ``SETTLE_STEP`` s or so."""

    def __init__(
        self,
        node: Node,
        started: float,
        horizon: float = DISCOVERY_HORIZON,
        quiet: float = SETTLE_QUIET,
        timeout: float = SETTLE_TIMEOUT,
    ) -> None:
        self.node, self.started = node, started
        self.horizon, self.quiet, self.timeout = horizon, quiet, timeout
        self.snapshot = graph_snapshot(node)
        self.changed = time.monotonic()
        self.history: list[str] = []  # each change: when, and the counts after it
        self.settled_after: float | None = None

    def step(self) -> bool:
        """Compare the graph with the last look; True once it has settled."""
        if self.settled_after is not None:
            return True
        snapshot = graph_snapshot(self.node)
        now = time.monotonic()
        if snapshot != self.snapshot:
            self.snapshot, self.changed = snapshot, now
            ends = sum(len(e) for _, e in snapshot.endpoints)
            self.history.append(
                f"{now - self.started:.2f} s: {len(snapshot.nodes)}n {len(snapshot.topics)}t {ends}e"
                + (f" ({snapshot.unnamed()} unnamed)" if snapshot.unnamed() else "")
            )
        age = now - self.started
        quiet = now - self.changed >= self.quiet and not snapshot.unnamed()
        if (age >= self.horizon and quiet) or age >= self.timeout:
            self.settled_after = age
            return True
        return False

    def describe(self) -> str:
        s = self.snapshot
        return (
            f"graph settled after {self.settled_after or 0.0:.2f} s: {len(s.nodes)} nodes, {len(s.topics)} topics, "
            f"{len(s.services)} services; changes (nodes, topics, endpoints) at {', '.join(self.history) or '-'}"
        )


class CliNode(GraphQueries):
    """The command's own node and executor on a private Context (closed on exit); the graph
    methods (``GraphQueries``) on what this node has discovered."""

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

    def settle_graph(self) -> GraphSettler:
        """Spin until the graph has settled (``GraphSettler``'s rule)."""
        settler = GraphSettler(self.node, self.started)
        while not settler.step():
            self.spin_for(SETTLE_STEP)
        return settler

    def discover(self, args: argparse.Namespace | None = None) -> None:
        """Before a whole-graph listing: spin exactly ``--spin-time`` when it is given (ros2cli's
        meaning), else until the graph has settled."""
        fixed = explicit_spin_time(args) if args is not None else None
        if fixed is not None:
            self.spin_for(fixed)
        else:
            self.settle_graph()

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

    def _node_names_and_namespaces(self) -> list:
        return self.node.get_node_names_and_namespaces()

    def _topic_names_and_types(self) -> list:
        return self.node.get_topic_names_and_types()

    def _service_names_and_types(self) -> list:
        return self.node.get_service_names_and_types()

    def _action_names_and_types(self) -> list:
        from rclpy.action import get_action_names_and_types

        return get_action_names_and_types(self.node)

    def count_publishers(self, topic: str) -> int:
        return self.node.count_publishers(topic)

    def count_subscribers(self, topic: str) -> int:
        return self.node.count_subscribers(topic)

    def topic_counts(self, topics: list[str]) -> list[tuple[int, int]]:
        return [(self.node.count_publishers(t), self.node.count_subscribers(t)) for t in topics]

    def endpoints(self, topic: str, publishers: bool) -> list[Endpoint]:
        """The publishers (or subscriptions) of ``topic``, each with ``topic info -v``'s text."""
        get = self.node.get_publishers_info_by_topic if publishers else self.node.get_subscriptions_info_by_topic
        return [Endpoint(i.node_name, i.node_namespace, str(i)) for i in get(topic)]

    def names_and_types_by_node(self, kind: str, name: str, namespace: str) -> list[tuple[str, list[str]]]:
        """``kind`` (one of ``graphview.BY_NODE``) of one node, e.g. its publishers."""
        from rclpy.action import graph as action_graph

        if kind not in BY_NODE:
            raise ValueError(f"unknown kind {kind!r}")
        if kind.startswith("action_"):
            return getattr(action_graph, f"get_{kind}_names_and_types_by_node")(self.node, name, namespace)
        return getattr(self.node, f"get_{kind}_names_and_types_by_node")(name, namespace)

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
