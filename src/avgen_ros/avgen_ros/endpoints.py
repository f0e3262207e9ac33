"""Incompatible peers of a node's topics, found from the ROS graph on a timer.

rclpy gives every publisher and subscription two event handlers by default (incompatible QoS,
incompatible type), each a waitable that rclpy's SingleThreadedExecutor adds to its wait set and
checks on every wake-up. A node of the loop wakes several times per low-level step, so on that
executor (``AVGEN_EXECUTOR=single``) they cost it about a third of its time (docs/performance.md).
Our nodes create their entities without them and :class:`EndpointWatch` warns about the same
faults instead, from the graph, when the number of peers on one of the node's topics changes: an
endpoint whose QoS cannot match (a best-effort publisher for a reliable subscription, say) or
whose type differs.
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


def _is_default(handler) -> bool:
    """Whether an event handler is one of rclpy's defaults (a callback given on purpose stays)."""
    return getattr(getattr(handler, "callback", None), "__name__", "").startswith("_default_")


def drop_event_handlers(node: Node) -> int:
    """Remove rclpy's default event handlers from entities made without
    :func:`no_publisher_events` (rclpy's own: /parameter_events, the sim-time /clock
    subscription); returns how many."""
    dropped = 0
    for entity in (*node.publishers, *node.subscriptions):
        handlers = [h for h in getattr(entity, "event_handlers", None) or [] if _is_default(h)]
        for h in handlers:
            node.remove_waitable(h)
            h.destroy()
        if handlers:
            # destroy_publisher/subscription iterate this list
            entity.event_handlers = [h for h in entity.event_handlers if h not in handlers]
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
        node = self.node
        sides = (
            ("publisher", node.subscriptions, node.count_publishers, node.get_publishers_info_by_topic),
            ("subscription", node.publishers, node.count_subscribers, node.get_subscriptions_info_by_topic),
        )
        out: list[str] = []
        for role, entities, count, infos in sides:
            for entity in list(entities):
                topic = entity.topic_name
                n = count(topic)
                if self._counts.get((role, topic)) == n:
                    continue
                peers = infos(topic)
                if _settled(peers):
                    self._counts[(role, topic)] = n
                for peer in peers:
                    # the publisher's profile offers, the subscription's requests
                    offered, requested = (
                        (peer.qos_profile, entity.qos_profile)
                        if role == "publisher"
                        else (entity.qos_profile, peer.qos_profile)
                    )
                    out += self._compare(topic, entity.msg_type, peer, role, offered, requested)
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
