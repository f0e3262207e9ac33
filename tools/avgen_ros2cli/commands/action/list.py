"""Output a list of action names"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("-t", "--show-types", action="store_true", help="Additionally show the action type")
    parser.add_argument(
        "-c", "--count-actions", action="store_true", help="Only display the number of actions discovered"
    )


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api.graphview import open_graph

    with open_graph(args) as graph:  # the daemon's graph, or a CliNode
        graph.discover(args)
        actions = graph.action_names_and_types()
    if args.count_actions:
        print(len(actions))
        return
    for name, types in actions:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
