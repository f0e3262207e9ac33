"""Trigger lifecycle state transition"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, add_node_name_arguments, lookup_timeout, positive_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    add_node_name_arguments(parser)
    parser.add_argument("transition", help="The lifecycle transition (its label, e.g. 'configure', or its id)")
    parser.add_argument(
        "--timeout",
        metavar="S",
        type=positive_float,
        default=None,
        help="Give up after S seconds without the node's answer (default: wait until the transition is done, "
        "as ros2cli)",
    )


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graph import CliNode
    from avgen_ros2cli.api.lifecycle import change_state, find_lifecycle_node, find_transition, get_transitions

    with CliNode(args) as cli:
        node = find_lifecycle_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))
        try:
            transitions = get_transitions(cli, node)
        except RuntimeError as exc:
            return f"Exception while calling service of node '{args.node_name}': {exc}"
        transition = find_transition(transitions, args.transition)
        if not change_state(cli, node, transition, args.timeout):
            # ros2cli prints this to stderr too, but exits 0; a failed transition exits 1 here
            # (as a failed `ros2 param set`), so scripts can tell.
            return "Transitioning failed"
    print("Transitioning successful")
    return None
