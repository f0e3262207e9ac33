"""Display bandwidth used by topic"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, positive_int

DEFAULT_WINDOW_SIZE = 100


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("topic", help="Topic name to monitor for bandwidth utilization")
    parser.add_argument(
        "--window",
        "-w",
        type=positive_int,
        default=DEFAULT_WINDOW_SIZE,
        metavar="WINDOW",
        help=f"maximum window size, in # of messages, for calculating rate (default: {DEFAULT_WINDOW_SIZE})",
    )


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api.topic import bw

    return bw(args)
