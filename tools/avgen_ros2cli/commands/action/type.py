"""Print an action's type"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("action_name", help="Name of the ROS action to get info (e.g. '/fibonacci')")


def main(args: argparse.Namespace) -> int:
    from avgen_ros2cli.api.action import action_types

    types = action_types(args)
    if types is None:
        return 1  # as ros2cli: nothing printed
    for action_type in types:
        print(action_type)
    return 0
