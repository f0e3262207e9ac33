"""Output a list of available transitions"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, add_node_name_arguments, lookup_timeout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    add_node_name_arguments(parser)
    parser.add_argument("-a", "--all", action="store_true", help="Display all existing transitions")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graph import CliNode
    from avgen_ros2cli.api.lifecycle import describe, find_lifecycle_node, get_transitions

    with CliNode(args) as cli:
        node = find_lifecycle_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))
        try:
            transitions = get_transitions(cli, node, all_transitions=args.all)
        except RuntimeError as exc:
            return f"Exception while calling service of node '{args.node_name}': {exc}"
    for description in transitions:
        print(describe(description))
    return None
