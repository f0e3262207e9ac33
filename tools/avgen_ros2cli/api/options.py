"""Command-line options shared by the graph verbs, importable without rclpy.

``ros2`` builds the parser of every verb on each call, so what ``add_arguments`` needs must be
cheap to import (rclpy costs about 0.1-0.3 s): the QoS choices are rclpy's short keys, written
out here (a test checks they still match rclpy's).
"""

from __future__ import annotations

import argparse

LIST_SPIN_TIME = 0.5  # ros2cli's DirectNode default (lookups settle this long after they succeed)
LOOKUP_TIMEOUT = 5.0  # the most a verb waits for the one topic / node / service it needs

# Discovering the whole graph (a listing without the daemon, or a daemon that just started):
# wait until it stops changing. A participant that is already running answers a new one only at
# its next periodic announcement (Fast DDS: every 3 s), and its endpoints and node names follow
# a little later, so remote nodes keep appearing for up to about 3.5 s after the command's node
# is created, with gaps of over 2 s between them (measured on 2 busy cores): the graph is taken
# as settled once DISCOVERY_HORIZON has passed, nothing has changed for SETTLE_QUIET and no
# endpoint still lacks its node's name; at most SETTLE_TIMEOUT.
DISCOVERY_HORIZON = 4.0
SETTLE_QUIET = 1.0
SETTLE_STEP = 0.1  # how often the graph is compared while it settles
SETTLE_TIMEOUT = 10.0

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
        help="Spin time in seconds to wait for discovery (only applies when not using an already running "
        "daemon; default: lists wait until the graph stops changing, at least "
        f"{DISCOVERY_HORIZON:g} s and at most {SETTLE_TIMEOUT:g} s; a verb that needs one topic, node or service "
        f"stops waiting as soon as it is found, after at most {LOOKUP_TIMEOUT:g} s)",
    )
    parser.add_argument("-s", "--use-sim-time", action="store_true", default=False, help="Enable ROS simulation time")
    parser.add_argument("--no-daemon", action="store_true", help="Do not spawn nor use an already running daemon")


def list_spin_time(args: argparse.Namespace) -> float:
    """A fixed spin time: ``--spin-time`` or ros2cli's 0.5 s (verbs that list the whole graph
    through ``avgen_ros2cli.api.graphview.open_graph`` wait for it to settle instead)."""
    value = getattr(args, "spin_time", None)
    return LIST_SPIN_TIME if value is None else value


def explicit_spin_time(args: argparse.Namespace) -> float | None:
    """``--spin-time`` when given: a listing that discovers the graph itself spins exactly that long."""
    return getattr(args, "spin_time", None)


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
