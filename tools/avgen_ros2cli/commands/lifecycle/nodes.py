"""Output a list of nodes with lifecycle"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("-a", "--all", action="store_true", help="Display all nodes even hidden ones")
    parser.add_argument("-c", "--count-nodes", action="store_true", help="Only display the number of nodes discovered")


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api.graphview import open_graph
    from avgen_ros2cli.api.lifecycle import lifecycle_nodes

    with open_graph(args) as graph:  # the daemon's graph, or a CliNode
        names = [n.full_name for n in lifecycle_nodes(graph, args.all, args)]
    if args.count_nodes:
        print(len(names))
    elif names:
        print(*names, sep="\n")
