"""Command-line options shared by the graph verbs, importable without rclpy.

``ros2`` builds the parser of every verb on each call, so what ``add_arguments`` needs must be
cheap to import (rclpy costs about 0.1-0.3 s): the QoS choices are rclpy's short keys, written
out here (a test checks they still match rclpy's).
"""

from __future__ import annotations

import argparse

LIST_SPIN_TIME = 0.5  # ros2cli's DirectNode default
LOOKUP_TIMEOUT = 5.0  # the most a verb waits for the one topic / node / service it needs

QOS_PROFILES = [
    "unknown",
    "default",
    "system_default",
    "sensor_data",
    "services_default",
    "parameters",
    "parameter_events",
    "action_status_default",
    "best_available",
]
QOS_RELIABILITY = ["system_default", "reliable", "best_effort", "unknown", "best_available"]
QOS_DURABILITY = ["system_default", "transient_local", "volatile", "unknown", "best_available"]
QOS_HISTORY = ["system_default", "keep_last", "keep_all", "unknown"]
QOS_LIVELINESS = ["system_default", "automatic", "manual_by_topic", "unknown", "best_available"]


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ros2cli's node strategy (``--spin-time``, ``--use-sim-time``, ``--no-daemon``)."""
    parser.add_argument(
        "--spin-time",
        type=float,
        default=None,
        help=f"Spin time in seconds to wait for discovery (default: {LIST_SPIN_TIME:.1f} s for lists; a verb "
        "that needs one topic, node or service stops waiting as soon as it is found, after at most "
        f"{LOOKUP_TIMEOUT:.0f} s)",
    )
    parser.add_argument("-s", "--use-sim-time", action="store_true", default=False, help="Enable ROS simulation time")
    parser.add_argument(
        "--no-daemon", action="store_true", help="Do not spawn nor use an already running daemon (always true here)"
    )


def list_spin_time(args: argparse.Namespace) -> float:
    """How long a whole-graph listing spins before it answers."""
    value = getattr(args, "spin_time", None)
    return LIST_SPIN_TIME if value is None else value


def lookup_timeout(args: argparse.Namespace) -> float:
    """The most a verb waits for the one topic / node / service it needs."""
    value = getattr(args, "spin_time", None)
    return LOOKUP_TIMEOUT if value is None else value


def add_qos_arguments(parser: argparse.ArgumentParser, verb: str, default_profile: str) -> None:
    """ros2cli's ``--qos-*`` options (``verb`` is 'subscribe' or 'publish')."""
    parser.add_argument(
        "--qos-profile",
        choices=QOS_PROFILES,
        default=default_profile,
        help=f"Quality of service preset profile to {verb} with (default: {default_profile})",
    )
    parser.add_argument(
        "--qos-depth",
        metavar="N",
        type=int,
        help=f"Queue size setting to {verb} with (overrides depth value of --qos-profile option)",
    )
    parser.add_argument(
        "--qos-history",
        choices=QOS_HISTORY,
        help=f"History of samples setting to {verb} with (overrides history value of --qos-profile option, "
        "default: keep_last)",
    )
    subscribing = verb == "subscribe"
    parser.add_argument(
        "--qos-reliability",
        choices=QOS_RELIABILITY,
        help=f"Quality of service reliability setting to {verb} with (overrides reliability value of "
        "--qos-profile option, default: "
        + ("Compatible profile with running endpoints)" if subscribing else "the profile's)"),
    )
    parser.add_argument(
        "--qos-durability",
        choices=QOS_DURABILITY,
        help=f"Quality of service durability setting to {verb} with (overrides durability value of "
        "--qos-profile option, default: "
        + ("Compatible profile with running endpoints)" if subscribing else "the profile's)"),
    )
    parser.add_argument(
        "--qos-liveliness",
        choices=QOS_LIVELINESS,
        help=f"Quality of service liveliness setting to {verb} with (overrides liveliness value of "
        "--qos-profile option)",
    )
    parser.add_argument(
        "--qos-liveliness-lease-duration-seconds",
        type=float,
        help=f"Quality of service liveliness lease duration setting to {verb} with (overrides liveliness "
        "lease duration value of --qos-profile option)",
    )


def add_node_name_arguments(parser: argparse.ArgumentParser, optional: bool = False) -> None:
    """The node argument of the ``param`` verbs."""
    parser.add_argument("node_name", nargs="?" if optional else None, help="Name of the ROS node")
    parser.add_argument("--include-hidden-nodes", action="store_true", help="Consider hidden nodes as well")


def positive_float(text: str) -> float:
    value = float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError("value must be a positive float")
    return value


def unsigned_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError("value must be non-negative integer")
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value <= 0:
        raise argparse.ArgumentTypeError("value must be a positive integer")
    return value
