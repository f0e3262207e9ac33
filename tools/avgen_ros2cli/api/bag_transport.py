"""Recording a live graph into a bag and playing a bag back, with rclpy (raw CDR, never deserialised).

Recording subscribes with ``raw=True`` to the topics it discovers (``get_topic_names_and_types``),
records each topic's offered QoS (``get_publishers_info_by_topic``) and the publisher's type hash,
and stamps messages with their DDS reception time, as rosbag2 does. Subscriptions adapt to the
offers like rosbag2's: reliable only if every publisher is reliable, transient local only if every
publisher is. Playing publishes the recorded bytes with QoS adapted the same way, at the recorded
timing scaled by the rate, optionally publishing ``/clock``.
"""

from __future__ import annotations

import importlib
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from avgen_ros2cli.api.bags import (
    Bag,
    BagError,
    BagWriter,
    Topic,
    TypeNotInstalled,
    message_definition,
    split_type,
    type_hash,
)

SETTLE_S = 1.0  # s every subscriber must stay matched before playing (--wait-for-subscribers)
LINGER_S = 1.0  # s the publishers stay after the last best-effort message
SUBSCRIPTION_DEPTH = 100  # deeper than rosbag2's 10: a burst of large messages is not dropped while writing


def log(level: str, name: str, text: str) -> None:
    print(f"[{level}] [{name}]: {text}", file=sys.stderr, flush=True)


def message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (TypeNotInstalled if its package is missing)."""
    pkg, namespace, typ = split_type(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{namespace}")
    except ImportError:
        raise TypeNotInstalled(
            f"message type '{type_name}' is not installed here (no Python package '{pkg}')"
        ) from None
    cls = getattr(module, typ, None)
    if cls is None:
        raise TypeNotInstalled(f"message type '{type_name}' is not installed here ({pkg}.{namespace} has no {typ})")
    return cls


def normalise_topic(name: str) -> str:
    """An absolute topic name; BagError for a name ROS would reject."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    full = name if name.startswith("/") else "/" + name
    try:
        validate_full_topic_name(full)
    except InvalidTopicNameException as exc:
        raise BagError(f"invalid topic name '{name}': {str(exc).splitlines()[0]}") from None
    return full


def _time(duration) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return QosTime(sec, nsec)


def qos_from_rclpy(q: QoSProfile) -> Qos:
    """An offered QoS as the graph reports it (history and depth are unknown there, as in rosbag2)."""
    return Qos(
        QosHistory(int(q.history)),
        int(q.depth),
        QosReliability(int(q.reliability)),
        QosDurability(int(q.durability)),
        _time(q.deadline),
        _time(q.lifespan),
        QosLiveliness(int(q.liveliness)),
        _time(q.liveliness_lease_duration),
        bool(q.avoid_ros_namespace_conventions),
    )


def adapted_qos(offers: list[Qos], depth: int) -> QoSProfile:
    """Reliable / transient local only when every offer is; otherwise best effort / volatile."""
    reliable = bool(offers) and all(o.reliability == QosReliability.RELIABLE for o in offers)
    latched = bool(offers) and all(o.durability == QosDurability.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def is_hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/") if part)


class _Stop:
    """SIGINT / SIGTERM set a flag; the loops end cleanly (the bag is closed, not aborted)."""

    def __init__(self) -> None:
        self.requested = False
        self._previous = {}

    def __enter__(self) -> _Stop:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.requested = True

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


class _RosNode:
    """A node on its own context, without rclpy's signal handlers (we handle stopping)."""

    def __init__(self, name: str) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(name, context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


# -- recording -------------------------------------------------------------------------------------
@dataclass
class RecordOptions:
    output: str
    storage: str = "mcap"
    topics: list[str] = field(default_factory=list)
    all_topics: bool = False
    include_hidden: bool = False
    wait_for_topics: float = 60.0  # s a named topic may take to appear (0: forever)
    flush_interval: float = 0.5  # s between chunk flushes (what a SIGKILL can lose)
    flush_bytes: int = 4 << 20  # ... or sooner, once this many message bytes wait unflushed
    polling_interval: float = 0.1  # s between graph queries
    node_name: str = "rosbag2_recorder"
    max_duration: float = 0.0  # s; stop by itself after this long (0: until Ctrl-C)


class Recorder:
    """``ros2 bag record``. Crash safety: every ``flush_interval`` seconds, and as soon as
    ``flush_bytes`` of messages wait unflushed, the open chunk is ended and written to the file
    (BagWriter.flush). A SIGKILL therefore loses at most the messages received since the last
    flush - under ``flush_interval`` s of them and under ``flush_bytes`` plus one message -
    besides those DDS had not delivered yet (at most SUBSCRIPTION_DEPTH per topic); the file
    is then read up to its last complete chunk (``ros2 bag info``, ``play``, replay) and
    ``ros2 bag reindex`` rewrites it with its index."""

    def __init__(self, options: RecordOptions) -> None:
        self.o = options
        self.named = [normalise_topic(t) for t in options.topics]
        self.subscribed: dict[str, int] = {}
        self.ignored: set[str] = set()
        self.unflushed = 0  # message bytes written since the last flush

    def _candidates(self, graph: dict[str, list[str]]) -> list[str]:
        if self.o.all_topics:
            return sorted(t for t in graph if self.o.include_hidden or not is_hidden(t))
        return self.named

    def _subscribe(self, ros: _RosNode, writer: BagWriter, topic: str, types: list[str]) -> None:
        name = self.o.node_name
        if len(types) > 1:
            self.ignored.add(topic)
            log("WARN", name, f"Topic '{topic}' has several types ({', '.join(types)}): not recorded")
            return
        typ = types[0]
        try:
            cls = message_class(typ)
            definition = message_definition(typ)
        except TypeNotInstalled as exc:
            if topic in self.named:
                raise BagError(f"cannot record {topic}: {exc}") from None
            self.ignored.add(topic)
            log("WARN", name, f"Topic '{topic}' not recorded: {exc}")
            return
        pubs = ros.node.get_publishers_info_by_topic(topic)
        offered = [qos_from_rclpy(p.qos_profile) for p in pubs]
        computed = type_hash(typ, definition)
        advertised = sorted({str(p.topic_type_hash) for p in pubs if str(p.topic_type_hash).startswith("RIHS01_")})
        if advertised and computed not in advertised:
            log("WARN", name, f"'{topic}': the publisher's {typ} differs from the definition installed here")
        handle = writer.add_topic(
            Topic(topic, typ, "cdr", offered, advertised[0] if advertised else computed, 0, definition)
        )

        def on_message(data: bytes, info: dict, handle: int = handle) -> None:
            writer.write(handle, int(info.get("received_timestamp") or time.time_ns()), data)
            self.unflushed += len(data)
            if self.unflushed >= self.o.flush_bytes:
                self._flush(writer)

        ros.node.create_subscription(cls, topic, on_message, adapted_qos(offered, SUBSCRIPTION_DEPTH), raw=True)
        self.subscribed[topic] = handle
        log("INFO", name, f"Subscribed to topic '{topic}'")

    def _flush(self, writer: BagWriter) -> None:
        writer.flush()
        self.unflushed = 0

    def run(self, on_ready: Callable[[], None] | None = None) -> BagWriter:
        writer = BagWriter(self.o.output, self.o.storage)
        ros = _RosNode(self.o.node_name)
        started = time.monotonic()
        next_poll = next_flush = 0.0
        missing_since_log = started
        try:
            with _Stop() as stop:
                log("INFO", self.o.node_name, f"Recording to '{self.o.output}' ({self.o.storage})...")
                if on_ready is not None:
                    on_ready()
                while not stop.requested:
                    now = time.monotonic()
                    if self.o.max_duration and now - started >= self.o.max_duration:
                        break
                    if now >= next_poll:
                        next_poll = now + self.o.polling_interval
                        graph = dict(ros.node.get_topic_names_and_types())
                        for topic in self._candidates(graph):
                            if topic in self.subscribed or topic in self.ignored or not graph.get(topic):
                                continue
                            if ros.node.count_publishers(topic) > 0:
                                self._subscribe(ros, writer, topic, graph[topic])
                        missing = [t for t in self.named if t not in self.subscribed]
                        if missing and self.o.wait_for_topics > 0 and now - started > self.o.wait_for_topics:
                            known = sorted(t for t in graph if not is_hidden(t))
                            raise BagError(
                                f"no publisher on {', '.join(missing)} within {self.o.wait_for_topics:g} s "
                                f"(topics in the graph: {', '.join(known) or 'none'}; "
                                "--wait-for-topics 0 waits forever)"
                            )
                        if missing and now - missing_since_log > 5.0:
                            missing_since_log = now
                            log("INFO", self.o.node_name, f"Waiting for a publisher on {', '.join(missing)}")
                    if now >= next_flush:
                        next_flush = now + self.o.flush_interval
                        self._flush(writer)
                    ros.executor.spin_once(timeout_sec=min(0.05, self.o.flush_interval))
            drain_until = time.monotonic() + 0.3  # what DDS delivered before the stop still gets written
            while time.monotonic() < drain_until:
                ros.executor.spin_once(timeout_sec=0.02)
        finally:
            try:
                writer.close()
            finally:
                ros.close()
            log("INFO", self.o.node_name, f"Recording stopped: {writer.message_count} messages in '{self.o.output}'")
        return writer


# -- playing ---------------------------------------------------------------------------------------
@dataclass
class PlayOptions:
    bag: str
    rate: float = 1.0
    topics: list[str] = field(default_factory=list)
    clock_hz: float = 0.0
    loop: bool = False
    delay: float = 0.0
    start_offset: float = 0.0
    wait_for_subscribers: float = 0.0  # s to wait until every subscriber of the played topics is matched
    node_name: str = "rosbag2_player"


class Player:
    def __init__(self, options: PlayOptions) -> None:
        self.o = options

    def run(self) -> int:
        name = self.o.node_name
        with Bag(self.o.bag) as bag:
            for w in bag.info.warnings:
                log("WARN", name, w)
            info = bag.info
            selected = [t for t in info.topics if t.count > 0]
            if self.o.topics:
                wanted = [normalise_topic(t) for t in self.o.topics]
                unknown = [t for t in wanted if info.topic(t) is None]
                if unknown:
                    raise BagError(
                        f"topic(s) {', '.join(unknown)} not in bag '{self.o.bag}' "
                        f"(it has: {', '.join(sorted(t.name for t in info.topics)) or 'no topics'})"
                    )
                selected = [info.topic(t) for t in wanted]
            classes, problems = {}, []
            for t in selected:
                try:
                    classes[t.name] = message_class(t.type)
                except TypeNotInstalled as exc:
                    problems.append(f"{t.name}: {exc}")
            if problems:
                raise BagError(
                    "cannot play "
                    + "; ".join(problems)
                    + " (install the package, or leave the topic out with --topics)"
                )
            ros = _RosNode(name)
            try:
                return self._play(ros, bag, selected, classes)
            finally:
                ros.close()

    def _play(self, ros: _RosNode, bag: Bag, selected: list[Topic], classes: dict[str, type]) -> int:
        from rosgraph_msgs.msg import Clock

        name = self.o.node_name
        pubs = {
            t.name: ros.node.create_publisher(classes[t.name], t.name, adapted_qos(t.offered_qos, 10)) for t in selected
        }
        clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        clock_pub = ros.node.create_publisher(Clock, "/clock", clock_qos) if self.o.clock_hz > 0 else None
        with _Stop() as stop:
            if self.o.wait_for_subscribers > 0:
                lonely = self._wait_for_subscribers(ros, pubs, stop)
                if lonely:
                    log(
                        "WARN",
                        name,
                        f"not every subscriber of {', '.join(lonely)} matched after {self.o.wait_for_subscribers:g} s",
                    )
            count = sum(t.count for t in selected)
            log(
                "INFO",
                name,
                f"Playing '{self.o.bag}': {count} messages on {len(selected)} topics at rate {self.o.rate:g}",
            )
            first = bag.info.start_ns + int(self.o.start_offset * 1e9)
            played = 0
            while not stop.requested:
                if not self._wait(time.monotonic() + self.o.delay, None, 0, stop):
                    break
                start = time.monotonic()

                def bag_time(wall: float, start: float = start) -> int:
                    return first + int((wall - start) * self.o.rate * 1e9)

                for topic, t, data in bag.messages(pubs):
                    if t < first:
                        continue
                    target = start + (t - first) / 1e9 / self.o.rate
                    if not self._wait(target, clock_pub, bag_time, stop):
                        break
                    pubs[topic.name].publish(data)
                    played += 1
                if not self.o.loop:
                    break
            for p in pubs.values():
                if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
                    p.wait_for_all_acked(rclpy.duration.Duration(seconds=2.0))
            if (
                played
                and not stop.requested
                and any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in pubs.values())
            ):
                # Best effort has no acknowledgements, and a subscriber drops what it has not
                # taken in yet from a publisher that goes away: stay a moment for the last ones.
                self._wait(time.monotonic() + LINGER_S, None, 0, stop)
        log("INFO", name, f"Playback finished: {played} messages published")
        return 0

    def _wait_for_subscribers(self, ros: _RosNode, pubs: dict, stop: _Stop) -> list[str]:
        """Wait until each publisher is matched with every subscription the graph lists on its topic
        (at least one), and that has held for SETTLE_S; returns the topics still lacking some.

        Matching is seen from the publisher's side only: the subscriber's side matches the
        publisher a moment later, and best-effort messages sent before that are dropped. Asking
        that the match hold for a while covers that moment and a graph still filling up."""

        def lacking() -> list[str]:
            return [
                topic
                for topic, pub in pubs.items()
                if pub.get_subscription_count() < max(1, ros.node.count_subscribers(topic))
            ]

        deadline = time.monotonic() + self.o.wait_for_subscribers
        since = None
        while not stop.requested and time.monotonic() < deadline:
            if lacking():
                since = None
            elif since is None:
                since = time.monotonic()
            elif time.monotonic() - since >= SETTLE_S:
                return []
            time.sleep(0.02)
        return lacking()

    def _wait(self, target: float, clock_pub, bag_time, stop: _Stop) -> bool:
        """Sleep until ``target`` (monotonic), publishing /clock at its rate; False when stopped."""
        from rosgraph_msgs.msg import Clock

        period = 1.0 / self.o.clock_hz if self.o.clock_hz > 0 else None
        while not stop.requested:
            now = time.monotonic()
            if clock_pub is not None and period is not None and now >= getattr(self, "_next_tick", 0.0):
                ns = bag_time(now)
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
                clock_pub.publish(msg)
                self._next_tick = now + period
            if now >= target:
                return True
            until = target if period is None else min(target, getattr(self, "_next_tick", target))
            time.sleep(max(0.0, min(until - now, 0.05)))
        return False
