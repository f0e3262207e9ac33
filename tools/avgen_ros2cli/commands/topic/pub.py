"""Publish a message to a topic"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, add_qos_arguments, positive_float


def _nonnegative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise ValueError("Value must be positive or zero")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("topic_name", help="Name of the ROS topic to publish to (e.g. '/chatter')")
    parser.add_argument("message_type", help="Type of the ROS message (e.g. 'std_msgs/String')")
    parser.add_argument(
        "values",
        nargs="?",
        default="{}",
        help="Values to fill the message with in YAML format (e.g. 'data: Hello World'), otherwise the message "
        "will be published with default values",
    )
    parser.add_argument(
        "-r", "--rate", metavar="N", type=positive_float, default=1.0, help="Publishing rate in Hz (default: 1)"
    )
    parser.add_argument(
        "-p", "--print", metavar="N", type=int, default=1, help="Only print every N-th published message (default: 1)"
    )
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-1", "--once", action="store_true", help="Publish one message and exit")
    group.add_argument(
        "-t", "--times", type=_nonnegative_int, default=0, help="Publish this number of times and then exit"
    )
    parser.add_argument(
        "-w",
        "--wait-matching-subscriptions",
        type=_nonnegative_int,
        default=None,
        help='Wait until finding the specified number of matching subscriptions. Defaults to 1 when using "-1"/'
        '"--once"/"--times", otherwise defaults to 0.',
    )
    parser.add_argument(
        "--max-wait-time-secs",
        type=positive_float,
        default=None,
        help="This sets the maximum wait time in seconds if --wait-matching-subscriptions is set. By default, "
        "this flag is not set meaning the publisher will wait endlessly.",
    )
    parser.add_argument(
        "--keep-alive",
        metavar="N",
        type=positive_float,
        default=0.1,
        help="Keep publishing node alive for N seconds after the last msg (default: 0.1)",
    )
    parser.add_argument("-n", "--node-name", help="Name of the created publishing node")
    add_qos_arguments(parser, "publish", "default")
    add_node_arguments(parser)


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.topic import pub

    return pub(args)
