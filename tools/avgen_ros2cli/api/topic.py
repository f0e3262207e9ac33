"""What ``ros2 topic echo | hz | bw | pub`` do once their arguments are parsed.

Kept apart from the verb modules, which ``ros2`` imports on every call to build its parser, so
that only the verb that runs pays for importing rclpy.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import yaml
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.qos import QoSReliabilityPolicy, qos_profile_sensor_data

from avgen_ros2cli.api.graph import CliNode, choose_subscription_qos, qos_from_args, resolve_topic_type
from avgen_ros2cli.api.messages import (
    SetFieldError,
    get_message,
    message_to_csv,
    message_to_yaml,
    new_message,
    set_message_fields,
)
from avgen_ros2cli.api.options import list_spin_time, lookup_timeout

ACK_TIMEOUT = 5.0  # the most a reliable publisher waits for its last messages to be acknowledged

# -- echo -------------------------------------------------------------------------------------


def python_filter(expr: str) -> Callable[[Any], bool]:
    """``--filter``: a Python expression of ``m``, the message (as ros2cli evaluates it)."""
    code = compile(expr, "<filter>", "eval")

    def accept(m: Any) -> bool:
        return bool(eval(code, {}, {"m": m}))

    return accept


class _Printer:
    """Formats each received message as ros2cli's echo does (YAML documents ending in ``---``)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.field = None
        if args.field is not None:
            self.field = [f for f in args.field.split(".") if f]
            if not self.field:
                raise RuntimeError(f"Invalid field value '{args.field}'")
        self.truncate = None if args.full_length else args.truncate_length
        self.accept = python_filter(args.filter_expr) if args.filter_expr else None
        self.done = False

    def __call__(self, msg: Any, info: Any) -> None:
        if self.done:
            return
        value = msg
        for name in self.field or []:
            try:
                value = getattr(value, name)
            except AttributeError as exc:
                raise RuntimeError(f"Invalid field '{'.'.join(self.field)}': {exc}") from None
        if self.accept is not None and not self.accept(value):
            return
        if self.args.once:
            self.done = True
        a = self.args
        if not hasattr(value, "get_fields_and_field_types"):  # a raw buffer or a selected non-message field
            if a.include_message_info:
                print("---Got new message, message info:---")
                print(info)
                print("---Message data:---")
            print(value, end="\n---\n", flush=True)
        elif a.csv:
            text = message_to_csv(value, truncate_length=self.truncate, no_arr=a.no_arr, no_str=a.no_str)
            if a.include_message_info:
                text = ",".join(str(x) for x in dict(info).values()) + "," + text
            print(text, flush=True)
        else:
            if a.include_message_info:
                print(yaml.safe_dump(dict(info)), end="---\n")
            text = message_to_yaml(
                value, truncate_length=self.truncate, no_arr=a.no_arr, no_str=a.no_str, flow_style=a.flow_style
            )
            print(text, end="---\n", flush=True)


def _message_lost(status: Any) -> None:
    print(
        f"A message was lost!!!\n\ttotal count change:{status.total_count_change}\n\ttotal count: {status.total_count}",
        end="---\n",
        flush=True,
    )


def echo(args: argparse.Namespace) -> str | None:
    """``ros2 topic echo``: subscribe with a QoS matching the publishers and print each message."""
    printer = _Printer(args)
    explicit_type = None
    if args.message_type is not None:
        try:
            explicit_type = get_message(args.message_type)
        except (AttributeError, ModuleNotFoundError, ValueError):
            raise RuntimeError("The passed message type is invalid") from None
    with CliNode(args) as cli:
        topic = cli.expand_topic(args.topic_name)
        if explicit_type is not None:
            # As ros2cli after its spin time: the publishers known so far decide the QoS.
            cli.wait_for_topic(topic, list_spin_time(args))
        msg_type = explicit_type or resolve_topic_type(cli, topic, lookup_timeout(args))
        if msg_type is None:
            print(f"WARNING: topic [{args.topic_name}] does not appear to be published yet")
            raise RuntimeError("Could not determine the type for the passed topic")
        # A topic can be known from another reader (a second echo) before its publishers are:
        # wait for a publisher, so its QoS (transient local for latched maps) decides ours.
        cli.spin_until(lambda: bool(cli.node.get_publishers_info_by_topic(topic)), lookup_timeout(args))
        qos = choose_subscription_qos(cli, topic, args)
        events = None if args.no_lost_messages else SubscriptionEventCallbacks(message_lost=_message_lost)
        try:
            cli.node.create_subscription(msg_type, topic, printer, qos, event_callbacks=events, raw=args.raw)
        except UnsupportedEventTypeError:
            cli.node.create_subscription(msg_type, topic, printer, qos, raw=args.raw)
        deadline = None if args.timeout is None else time.monotonic() + args.timeout
        cli.spin_until(lambda: printer.done or (deadline is not None and time.monotonic() >= deadline), None)
    return None


# -- hz ---------------------------------------------------------------------------------------


class RateMeter:
    """Arrival intervals of the last ``window`` messages; one report per second of arrivals."""

    def __init__(self, clock: Clock, window: int, accept: Any = None) -> None:
        self.clock = clock
        self.accept = accept
        self.intervals: deque[int] = deque(maxlen=max(window, 1))
        self.first_ns = -1
        self.last_ns = 0
        self.last_report_ns = 0

    def on_message(self, msg: Any) -> None:
        if self.accept is not None and not self.accept(msg):
            return
        now = self.clock.now().nanoseconds
        if now == 0:  # sim time not received yet, or reset
            if self.intervals:
                print("time has reset, resetting counters", flush=True)
                self.intervals.clear()
            return
        if self.first_ns < 0 or self.first_ns > now:
            self.first_ns = now
            self.intervals.clear()
        else:
            self.intervals.append(now - self.last_ns)
        self.last_ns = now

    def report(self) -> str | None:
        """The rate line(s), at most once per second of message arrivals."""
        if not self.intervals:
            return None
        if self.last_report_ns == 0:
            self.last_report_ns = self.last_ns
            return None
        if self.last_ns < self.last_report_ns + 1_000_000_000:
            return None
        n = len(self.intervals)
        mean = sum(self.intervals) / n
        rate = 1.0 / mean if mean > 0 else 0.0
        std = math.sqrt(sum((x - mean) ** 2 for x in self.intervals) / n)
        self.last_report_ns = self.last_ns
        low, high = min(self.intervals) * 1e-9, max(self.intervals) * 1e-9
        return (
            f"average rate: {rate * 1e9:.3f}\n\tmin: {low:.3f}s max: {high:.3f}s std dev: {std * 1e-9:.5f}s window: {n}"
        )


def hz(args: argparse.Namespace) -> None:
    """``ros2 topic hz``: print the arrival rate about once a second until interrupted."""
    accept = python_filter(args.filter_expr) if args.filter_expr else None
    with CliNode(args) as cli:
        topic = cli.expand_topic(args.topic_name)
        msg_type = resolve_topic_type(cli, topic, lookup_timeout(args))
        if msg_type is None:  # as ros2cli: say so, then wait for it
            print(f"WARNING: topic [{args.topic_name}] does not appear to be published yet", flush=True)
            msg_type = resolve_topic_type(cli, topic, None)
        clock = Clock(clock_type=ClockType.SYSTEM_TIME) if args.use_wtime else cli.node.get_clock()
        meter = RateMeter(clock, args.window_size, accept)
        cli.node.create_subscription(msg_type, topic, meter.on_message, qos_profile_sensor_data)
        while True:
            cli.spin_once(0.1)
            line = meter.report()
            if line:
                print(line, flush=True)


# -- bw ---------------------------------------------------------------------------------------


class BandwidthMeter:
    """Serialized sizes and arrival times of the last ``window`` messages."""

    def __init__(self, window: int) -> None:
        self.samples: deque[tuple[float, int]] = deque(maxlen=window)

    def on_message(self, data: bytes) -> None:
        self.samples.append((time.monotonic(), len(data)))

    def report(self) -> str | None:
        if len(self.samples) < 2:
            return None
        elapsed = time.monotonic() - self.samples[0][0]
        if elapsed <= 0:
            return None
        sizes = [size for _, size in self.samples]
        per_second = sum(sizes) / elapsed
        unit, scale = ("B", 1.0) if per_second < 1000 else ("KB", 1e3) if per_second < 1e6 else ("MB", 1e6)
        mean, low, high = sum(sizes) / len(sizes) / scale, min(sizes) / scale, max(sizes) / scale
        return (
            f"{per_second / scale:.2f} {unit}/s from {len(sizes)} messages\n"
            f"\tMessage size mean: {mean:.2f} {unit} min: {low:.2f} {unit} max: {high:.2f} {unit}"
        )


def bw(args: argparse.Namespace) -> None:
    """``ros2 topic bw``: print the received bandwidth once a second until interrupted."""
    with CliNode(args) as cli:
        topic = cli.expand_topic(args.topic)
        msg_type = resolve_topic_type(cli, topic, lookup_timeout(args))
        if msg_type is None:  # as ros2cli: say so, then wait for it
            print(f"WARNING: topic [{args.topic}] does not appear to be published yet", flush=True)
            msg_type = resolve_topic_type(cli, topic, None)
        meter = BandwidthMeter(args.window)
        cli.node.create_subscription(msg_type, topic, meter.on_message, qos_profile_sensor_data, raw=True)
        print(f"Subscribed to [{args.topic}]", flush=True)

        def report() -> None:
            line = meter.report()
            if line:
                print(line, flush=True)

        cli.node.create_timer(1.0, report)
        cli.spin_until(lambda: False, None)


# -- pub --------------------------------------------------------------------------------------


def parse_values(text: str) -> dict:
    """The YAML mapping to fill the message with; RuntimeError for anything else."""
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise RuntimeError(f"The passed value is not valid YAML: {problem}{where}") from None
    if not isinstance(values, dict):
        raise RuntimeError("The passed value needs to be a dictionary in YAML format")
    return values


def pub(args: argparse.Namespace) -> str | None:
    """``ros2 topic pub``: publish the message once, N times or at a rate until interrupted."""
    # Everything that can be checked without the graph is checked first, so a typo fails at once.
    try:
        msg_type = get_message(args.message_type)
    except (AttributeError, ModuleNotFoundError, ValueError):
        raise RuntimeError("The passed message type is invalid") from None
    values = parse_values(args.values)
    msg = new_message(msg_type)
    try:
        stamp_setters = set_message_fields(msg, values, expand_header_auto=True, expand_time_now=True)
    except SetFieldError as exc:
        return f"Failed to populate field: {exc}"
    times = 1 if args.once else args.times
    wait_for = args.wait_matching_subscriptions
    if wait_for is None:
        if args.max_wait_time_secs is not None:
            return "--max-wait-time-secs option is only effective with --wait-matching-subscriptions"
        wait_for = int(times != 0)
    qos = qos_from_args(args)

    with CliNode(args, node_name=args.node_name) as cli:
        topic = cli.expand_topic(args.topic_name)
        publisher = cli.node.create_publisher(msg_type, topic, qos)
        if wait_for:
            print(f"Waiting for at least {wait_for} matching subscription(s)...", flush=True)
            if not cli.spin_until(lambda: publisher.get_subscription_count() >= wait_for, args.max_wait_time_secs):
                return (
                    f"Timed out waiting for subscribers: Expected {wait_for} subscribers but only got "
                    f"{publisher.get_subscription_count()} subscribers"
                )
        print("publisher: beginning loop", flush=True)
        count = 0
        last_publish = time.monotonic()

        def publish() -> None:
            nonlocal count, last_publish
            stamp = cli.node.get_clock().now().to_msg()
            for setter in stamp_setters:
                setter(stamp)
            count += 1
            if args.print and count % args.print == 0:
                print(f"publishing #{count}: {msg!r}\n", flush=True)
            publisher.publish(msg)
            last_publish = time.monotonic()

        publish()
        if times != 1:
            timer = cli.node.create_timer(1.0 / args.rate, publish)
            cli.spin_until(lambda: times != 0 and count >= times, None)
            cli.node.destroy_timer(timer)
        # Let the last messages reach every subscriber: reliable ones acknowledge them; then stay
        # alive for the rest of --keep-alive as ros2cli does.
        if qos.reliability == QoSReliabilityPolicy.RELIABLE:
            publisher.wait_for_all_acked(Duration(seconds=max(ACK_TIMEOUT, args.keep_alive)))
        cli.spin_for(last_publish + args.keep_alive - time.monotonic())
    return None
