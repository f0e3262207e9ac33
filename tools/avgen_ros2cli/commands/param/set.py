"""Set parameter"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, add_node_name_arguments, lookup_timeout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    add_node_name_arguments(parser)
    parser.add_argument("parameter_name", help="Name of the parameter")
    parser.add_argument("value", help="Value of the parameter")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graph import CliNode
    from avgen_ros2cli.api.params import find_node, set_parameter, value_from_string

    value = value_from_string(args.value)
    with CliNode(args) as cli:
        node = find_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))
        result = set_parameter(cli, node.full_name, args.parameter_name, value)
    if not result.successful:
        # ros2cli prints this to stderr too, but exits 0; a failed set exits 1 here.
        return "Setting parameter failed" + (f": {result.reason}" if result.reason else "")
    print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
    return None
