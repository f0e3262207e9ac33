"""Output a list of available nodes"""

from __future__ import annotations

import argparse
import sys

from avgen_ros2cli.api.options import add_node_arguments

DUPLICATE_WARNING = (
    "WARNING: Be aware that there are nodes in the graph that share an exact name, which can have unintended "
    "side effects."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("-a", "--all", action="store_true", help="Display all nodes even hidden ones")
    parser.add_argument("-c", "--count-nodes", action="store_true", help="Only display the number of nodes discovered")


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api.graphview import open_graph

    with open_graph(args) as graph:
        graph.discover(args)
        names = sorted(n.full_name for n in graph.node_names(include_hidden=args.all))
    if args.count_nodes:
        print(len(names))
        return
    if len(set(names)) != len(names):
        print(DUPLICATE_WARNING, file=sys.stderr)
    if names:
        print(*names, sep="\n")
