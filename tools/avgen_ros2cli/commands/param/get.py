"""Get parameter"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, add_node_name_arguments, lookup_timeout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    add_node_name_arguments(parser)
    parser.add_argument("name", help="Name of the parameter")
    parser.add_argument("--hide-type", action="store_true", help="Hide the type information")


def main(args: argparse.Namespace) -> str | None:
    from rcl_interfaces.msg import ParameterType

    from avgen_ros2cli.api.graph import CliNode
    from avgen_ros2cli.api.params import LABELS, find_node, get_parameters, raw_value

    with CliNode(args) as cli:
        node = find_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))
        values = get_parameters(cli, node.full_name, [args.name])
    if not values:  # the parameter is not declared
        return "Parameter not set"
    value = values[0]
    if value.type == ParameterType.PARAMETER_NOT_SET:
        print("Parameter not set.")
        return None
    if value.type not in LABELS:
        return f"Unknown parameter type '{value.type}'"
    data = raw_value(value)
    if args.hide_type:
        print(data)
    else:
        print(LABELS[value.type], data)
    return None
