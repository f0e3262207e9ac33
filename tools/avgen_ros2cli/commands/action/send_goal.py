"""Send an action goal"""

from __future__ import annotations

import argparse
import sys

from avgen_ros2cli.api.options import add_node_arguments, positive_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action_name", help="Name of the ROS action (e.g. '/fibonacci')")
    parser.add_argument("action_type", help="Type of the ROS action (e.g. 'avgen_msgs/action/FindSound')")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("goal", nargs="?", default="{}", help="Goal request values in YAML format (e.g. '{order: 10}')")
    group.add_argument("--stdin", action="store_true", help="Read goal from standard input")
    parser.add_argument("-f", "--feedback", action="store_true", help="Echo feedback messages for the goal")
    parser.add_argument(
        "--server-timeout",
        metavar="S",
        type=positive_float,
        default=None,
        help="Give up after S seconds without an action server (default: wait until one appears, as ros2cli)",
    )
    add_node_arguments(parser)


def main(args: argparse.Namespace) -> int | str | None:
    from avgen_ros2cli.api.action import send_goal

    return send_goal(args, sys.stdin.read() if args.stdin else args.goal)
