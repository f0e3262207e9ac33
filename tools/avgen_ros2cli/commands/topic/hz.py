"""Print the average publishing rate to screen"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, unsigned_int

DEFAULT_WINDOW_SIZE = 10000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("topic_name", help="Name of the ROS topic to listen to (e.g. '/chatter')")
    parser.add_argument(
        "--window",
        "-w",
        dest="window_size",
        type=unsigned_int,
        default=DEFAULT_WINDOW_SIZE,
        metavar="WINDOW",
        help=f"window size, in # of messages, for calculating rate (default: {DEFAULT_WINDOW_SIZE})",
    )
    parser.add_argument(
        "--filter",
        dest="filter_expr",
        default=None,
        metavar="EXPR",
        help="only measure messages matching the specified Python expression",
    )
    parser.add_argument(
        "--wall-time",
        dest="use_wtime",
        action="store_true",
        default=False,
        help="calculates rate using wall time which can be helpful when clock is not published during simulation",
    )


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api.topic import hz

    return hz(args)
