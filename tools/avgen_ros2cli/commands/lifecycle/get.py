"""Get lifecycle state for one or more nodes"""

from __future__ import annotations

import argparse
import contextlib
import sys

from avgen_ros2cli.api.options import add_node_arguments, lookup_timeout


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
    from avgen_ros2cli.api.lifecycle import find_lifecycle_node, get_state

    if not args.node_name:
        return _every_node(args)
    with CliNode(args) as cli:
        node = find_lifecycle_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))
        try:
            state = get_state(cli, node)
        except RuntimeError as exc:
            return f"Exception while calling service of node '{node}': {exc}"
    print(f"{state.label} [{state.id}]")
    return None


def _every_node(args: argparse.Namespace) -> None:
    """Without a node: the state of every lifecycle node of the graph, which is listed as
    ``lifecycle nodes`` lists it (through the daemon unless --no-daemon)."""
    from avgen_ros2cli.api.graph import CliNode
    from avgen_ros2cli.api.graphview import open_graph
    from avgen_ros2cli.api.lifecycle import get_state, lifecycle_nodes

    with contextlib.ExitStack() as stack:
        # The calls need a node of this command's own: created first, it discovers the nodes'
        # services while the daemon answers (each call still waits for its service).
        cli = stack.enter_context(CliNode(args))
        graph = cli if args.no_daemon else stack.enter_context(open_graph(args))  # the daemon's, or a CliNode
        for node in lifecycle_nodes(graph, args.include_hidden_nodes, args):
            try:
                state = get_state(cli, node.full_name)
            except RuntimeError as exc:  # as ros2lifecycle: reported, the other nodes still printed
                print(f"Exception while calling service of node '{node.full_name}': {exc}", file=sys.stderr)
                continue
            print(f"{node.full_name}: {state.label} [{state.id}]")
