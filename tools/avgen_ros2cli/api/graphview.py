"""The graph as the list and info verbs see it: through the daemon, or through a node of their own.

``open_graph(args)`` is ros2cli's NodeStrategy: without ``--no-daemon`` it asks the running daemon,
starting it first when there is none (the first answer of a new daemon comes once its graph has
settled); with ``--no-daemon``, or when the daemon cannot be started (one line on stderr says
why), the command's own ``CliNode``, whose listings wait until the graph has settled. Both have
the same graph methods (``GraphQueries``, on a few primitives each implements). Nothing here
imports rclpy: through the daemon a listing costs a Python start and a few socket round trips.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

from avgen_ros2cli.api import daemon
from avgen_ros2cli.api.options import LIST_SPIN_TIME, LOOKUP_TIMEOUT

# What ``names_and_types_by_node`` answers: rclpy's get_<kind>_names_and_types_by_node.
BY_NODE = ("subscriber", "publisher", "service", "client", "action_server", "action_client")
POLL = 0.1  # how often a lookup through the daemon asks again
HIDDEN_NODE_PREFIX = "_"
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"  # what rmw reports before a node's graph information arrives


class NodeName(NamedTuple):
    name: str
    namespace: str
    full_name: str


class Endpoint(NamedTuple):
    """A publisher or subscription of a topic; ``text`` is rclpy's TopicEndpointInfo as printed."""

    node_name: str
    node_namespace: str
    text: str


def absolute_name(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def node_name(name: str, namespace: str) -> NodeName:
    return NodeName(name, namespace, namespace + ("" if namespace.endswith("/") else "/") + name)


def node_name_is_hidden(name: str) -> bool:
    return not name or name.startswith(HIDDEN_NODE_PREFIX)


def name_is_hidden(name: str) -> bool:
    """rclpy's topic_or_service_is_hidden: some token of the name starts with '_'."""
    return any(token.startswith("_") for token in name.split("/") if token)


def _names_and_types(found: list, include_hidden: bool) -> list[tuple[str, list[str]]]:
    return sorted((n, list(t)) for n, t in found if include_hidden or not name_is_hidden(n))


class GraphQueries:
    """The graph methods of the verbs, the same through the daemon (``DaemonGraph``) and through a
    node of the command's own (``graph.CliNode``). Each implements the primitives: the graph's
    node names and namespaces, topic / service / action names and types (as rclpy answers them),
    a topic's ``endpoints`` and ``spin_until`` (wait, bounded, until a condition holds)."""

    def _node_names_and_namespaces(self) -> list:
        raise NotImplementedError

    def _topic_names_and_types(self) -> list:
        raise NotImplementedError

    def _service_names_and_types(self) -> list:
        raise NotImplementedError

    def _action_names_and_types(self) -> list:
        raise NotImplementedError

    def endpoints(self, topic: str, publishers: bool) -> list[Endpoint]:
        raise NotImplementedError

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        raise NotImplementedError

    def topic_names_and_types(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        return _names_and_types(self._topic_names_and_types(), include_hidden)

    def topic_types(self, topic: str) -> list[str] | None:
        for name, types in self._topic_names_and_types():
            if name == topic:
                return list(types)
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
        return self.spin_until(
            lambda: all(e.node_name != UNKNOWN_NODE_NAME for p in (True, False) for e in self.endpoints(topic, p)),
            timeout,
        )

    def node_names(self, include_hidden: bool = False) -> list[NodeName]:
        names = [node_name(n, ns) for n, ns in self._node_names_and_namespaces()]
        return [n for n in names if include_hidden or not node_name_is_hidden(n.name)]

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
        return {name for name, _ in self._service_names_and_types()}

    def service_names_and_types(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        return _names_and_types(self._service_names_and_types(), include_hidden)

    def action_names_and_types(self) -> list[tuple[str, list[str]]]:
        """Every action of the graph (hidden ones too, as ros2action lists them), sorted."""
        return _names_and_types(self._action_names_and_types(), include_hidden=True)


class DaemonGraph(GraphQueries):
    """The graph through the daemon's node (see ``avgen_ros2cli.api.daemon``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.waited = False  # a lookup found its topic / node only after asking again

    def __enter__(self) -> DaemonGraph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        pass

    def _batch(self, calls: list[tuple[str, list[Any]]]) -> list[Any]:
        try:
            answers = daemon.request(self.path, calls)
        except daemon.DaemonUnavailable as exc:
            raise RuntimeError(f"The daemon stopped answering: {exc}") from None
        for answer in answers:
            if "error" in answer:
                raise RuntimeError(answer["error"])
        return [a["ok"] for a in answers]

    def _call(self, method: str, *args: Any) -> Any:
        return self._batch([(method, list(args))])[0]

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Ask again until ``condition()`` holds (True) or ``timeout`` s pass (False)."""
        deadline = time.monotonic() + timeout
        first = True
        while not condition():
            if time.monotonic() >= deadline:
                return False
            first = False
            time.sleep(POLL)
        self.waited = self.waited or not first
        return True

    # -- the verbs' graph methods (as CliNode's) ------------------------------------------------

    def discover(self, args: argparse.Namespace | None = None) -> None:
        """Nothing to wait for: the daemon's graph has settled (``--spin-time`` does not apply)."""

    def settle(self, seconds: float = LIST_SPIN_TIME) -> None:
        """After a lookup: if its topic / node was only just discovered, wait until the daemon's
        graph has not changed for ``seconds`` (its other endpoints arrive at about that time)."""
        if not self.waited:
            return
        deadline = time.monotonic() + LOOKUP_TIMEOUT
        last, since = self._call("signature"), time.monotonic()
        while time.monotonic() - since < seconds and time.monotonic() < deadline:
            time.sleep(POLL)
            now = self._call("signature")
            if now != last:
                last, since = now, time.monotonic()

    def expand_topic(self, topic: str) -> str:
        return self._call("expand_topic", topic)

    def _node_names_and_namespaces(self) -> list:
        return self._call("get_node_names_and_namespaces")

    def _topic_names_and_types(self) -> list:
        return self._call("get_topic_names_and_types")

    def _service_names_and_types(self) -> list:
        return self._call("get_service_names_and_types")

    def _action_names_and_types(self) -> list:
        return self._call("get_action_names_and_types")

    def count_publishers(self, topic: str) -> int:
        return self._call("count_publishers", topic)

    def count_subscribers(self, topic: str) -> int:
        return self._call("count_subscribers", topic)

    def topic_counts(self, topics: list[str]) -> list[tuple[int, int]]:
        """(publishers, subscribers) of each topic, in one request."""
        calls = [(m, [t]) for t in topics for m in ("count_publishers", "count_subscribers")]
        counts = self._batch(calls)
        return list(zip(counts[0::2], counts[1::2], strict=True))

    def endpoints(self, topic: str, publishers: bool) -> list[Endpoint]:
        return [Endpoint(*e) for e in self._call("endpoints", topic, publishers)]

    def names_and_types_by_node(self, kind: str, name: str, namespace: str) -> list[tuple[str, list[str]]]:
        return [(n, list(t)) for n, t in self._call("names_and_types_by_node", kind, name, namespace)]


def open_graph(args: argparse.Namespace) -> Any:
    """The daemon's graph (starting the daemon if needed) unless ``--no-daemon``; else, or when
    the daemon cannot be used (one line on stderr), a ``CliNode`` of the command's own."""
    if not getattr(args, "no_daemon", False):
        try:
            path = daemon.socket_path()
            if not daemon.spawn(daemon.START_TIMEOUT):  # a new daemon answers once it has settled
                daemon.call(path, "ping", timeout=daemon.START_TIMEOUT)  # one still settling, likewise
            return DaemonGraph(path)
        except (daemon.DaemonUnavailable, RuntimeError) as exc:
            print(f"The daemon is not available ({exc}): discovering the graph directly", file=sys.stderr)
    from avgen_ros2cli.api.graph import CliNode

    return CliNode(args)
