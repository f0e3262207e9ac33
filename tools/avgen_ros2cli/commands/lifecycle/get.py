"""Get lifecycle state for one or more nodes"""

from __future__ import annotations

import argparse
import sys

from avgen_ros2cli.api.options import add_node_arguments, list_spin_time, lookup_timeout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument(
        "node_name",
        nargs="?",
        help="Name of the ROS node. If no name is provided, then get the state for all nodes.",
    )
    parser.add_argument("--include-hidden-nodes", action="store_true", help="Consider hidden nodes as well")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graph import CliNode
    from avgen_ros2cli.api.lifecycle import find_lifecycle_node, get_state, lifecycle_nodes

    with CliNode(args) as cli:
        if args.node_name:
            node = find_lifecycle_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))
            try:
                state = get_state(cli, node)
            except RuntimeError as exc:
                return f"Exception while calling service of node '{node}': {exc}"
            print(f"{state.label} [{state.id}]")
            return None
        for node in lifecycle_nodes(cli, args.include_hidden_nodes, list_spin_time(args)):
            try:
                state = get_state(cli, node.full_name)
            except RuntimeError as exc:  # as ros2lifecycle: reported, the other nodes still printed
                print(f"Exception while calling service of node '{node.full_name}': {exc}", file=sys.stderr)
                continue
            print(f"{node.full_name}: {state.label} [{state.id}]")
    return None
