"""Show descriptive information about declared parameters"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, add_node_name_arguments, lookup_timeout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    add_node_name_arguments(parser)
    parser.add_argument("parameter_names", nargs="+", help="Names of the parameters")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graph import CliNode
    from avgen_ros2cli.api.params import describe_lines, describe_parameters, find_node, list_parameters

    with CliNode(args) as cli:
        node = find_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))
        descriptors = describe_parameters(cli, node.full_name, args.parameter_names)
        # A node answers no descriptor at all when one of the names is not declared (rclpy and
        # rclcpp alike): ros2cli then prints nothing and exits 0; here it is an error that names them.
        declared = set(list_parameters(cli, node.full_name)) if len(descriptors) < len(args.parameter_names) else None
    for descriptor in descriptors:
        print("\n".join(describe_lines(descriptor)))
    if declared is not None:
        missing = [n for n in args.parameter_names if n not in declared]
        return f"Parameter not declared: {', '.join(missing or args.parameter_names)}"
    return None
