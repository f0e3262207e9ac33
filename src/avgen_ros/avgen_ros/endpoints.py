"""Incompatible peers of a node's topics, found from the ROS graph on a timer.

rclpy gives every publisher and subscription two event handlers by default (incompatible QoS,
incompatible type), each a waitable that the executor adds to its wait set and checks on every
wake-up. A node of the loop wakes several times per low-level step, so they cost it about a
third of its executor's time (docs/performance.md). Our nodes create their entities without them
and :class:`EndpointWatch` warns about the same faults instead, from the graph, when the number of
peers on one of the node's topics changes: an endpoint whose QoS cannot match (a best-effort
publisher for a reliable subscription, say) or whose type differs.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSCompatibility, QoSProfile, qos_check_compatible


def no_publisher_events() -> PublisherEventCallbacks:
    return PublisherEventCallbacks(use_default_callbacks=False)


def no_subscription_events() -> SubscriptionEventCallbacks:
    return SubscriptionEventCallbacks(use_default_callbacks=False)


UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"  # an endpoint discovered before its node's name arrived


def _settled(peers) -> bool:
    return all(p.node_name != UNKNOWN_NODE for p in peers)


def _matching_part(profile: QoSProfile) -> QoSProfile:
    """Reliability and durability only: the graph reports an unset deadline or liveliness lease as
    a huge duration, which the check would take for one that is set (this stack sets neither)."""
    return QoSProfile(depth=1, reliability=profile.reliability, durability=profile.durability)


def type_name(msg_type: type) -> str:
    """``pkg/msg/Name`` of a message class, as the graph names topic types."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def drop_event_handlers(node: Node) -> int:
    """Remove the default event handlers of entities made without :func:`no_publisher_events`
    (rclpy's own: /parameter_events, the sim-time /clock subscription); returns how many."""
    dropped = 0
    for entity in (*node.publishers, *node.subscriptions):
        handlers = list(getattr(entity, "event_handlers", []) or [])
        for h in handlers:
            node.remove_waitable(h)
            h.destroy()
        if handlers:
            entity.event_handlers = []  # destroy_publisher/subscription iterate this list
            dropped += len(handlers)
    return dropped


class EndpointWatch:
    """Warn (``warn(text)``) once per peer whose QoS or type does not match one of ``node``'s
    publishers or subscriptions; :meth:`check` re-reads a topic's peers only when their count
    changes, so a quiet graph costs one count per topic."""

    MAX_TOLD = 1024

    def __init__(self, node: Node, warn: Callable[[str], None]) -> None:
        self.node, self.warn = node, warn
        self._counts: dict[tuple[str, str], int] = {}
        self._told: set[tuple] = set()

    def check(self) -> list[str]:
        """One pass over the node's topics; returns the warnings it gave."""
        drop_event_handlers(self.node)  # entities rclpy made since the last pass
        out: list[str] = []
        for sub in list(self.node.subscriptions):
            topic = sub.topic_name
            n = self.node.count_publishers(topic)
            if self._counts.get(("sub", topic)) == n:
                continue
            peers = self.node.get_publishers_info_by_topic(topic)
            if _settled(peers):
                self._counts[("sub", topic)] = n
            for peer in peers:
                out += self._compare(topic, sub.msg_type, peer, "publisher", peer.qos_profile, sub.qos_profile)
        for pub in list(self.node.publishers):
            topic = pub.topic_name
            n = self.node.count_subscribers(topic)
            if self._counts.get(("pub", topic)) == n:
                continue
            peers = self.node.get_subscriptions_info_by_topic(topic)
            if _settled(peers):
                self._counts[("pub", topic)] = n
            for peer in peers:
                out += self._compare(topic, pub.msg_type, peer, "subscription", pub.qos_profile, peer.qos_profile)
        for text in out:
            self.warn(text)
        return out

    def _compare(self, topic: str, msg_type: type, peer, role: str, offered, requested) -> list[str]:
        if not _settled([peer]):
            return []  # discovered before its node: looked at again on the next pass
        who = f"{peer.node_namespace.rstrip('/')}/{peer.node_name}"
        key = (topic, role, bytes(peer.endpoint_gid))
        if key in self._told:
            return []
        out = []
        ours = type_name(msg_type)
        if peer.topic_type != ours:
            out.append(
                f"a {role} of {who} on {topic} uses type {peer.topic_type}, this node {ours}: "
                "no messages pass between them"
            )
        else:
            compatibility, reason = qos_check_compatible(_matching_part(offered), _matching_part(requested))
            if compatibility == QoSCompatibility.ERROR:
                out.append(
                    f"a {role} of {who} on {topic} has incompatible QoS: no messages pass between them "
                    f"({reason.strip()})"
                )
        if out:
            if len(self._told) >= self.MAX_TOLD:
                self._told.clear()
            self._told.add(key)
        return out
