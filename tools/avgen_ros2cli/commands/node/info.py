"""Output information about a node"""

from __future__ import annotations

import argparse
import sys

from avgen_ros2cli.api.options import add_node_arguments, lookup_timeout

SECTIONS = [  # the title and the graphview.BY_NODE kind of each section, in ros2cli's order
    ("Subscribers", "subscriber"),
    ("Publishers", "publisher"),
    ("Service Servers", "service"),
    ("Service Clients", "client"),
    ("Action Servers", "action_server"),
    ("Action Clients", "action_client"),
]
NONUNIQUE_WARNING = (
    "WARNING: Be aware that there are {count} nodes in the graph that share the exact name '{name}'. This can "
    "have unintended side effects. The output of 'ros2 node info' may be incomplete."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("node_name", help="Fully qualified node name to request information with Node Interfaces")
    parser.add_argument(
        "--include-hidden", action="store_true", help="Display hidden topics, services, and actions as well"
    )


def _print_section(title: str, names_and_types: list[tuple[str, list[str]]], include_hidden: bool) -> None:
    from avgen_ros2cli.api.graphview import name_is_hidden

    print(f"  {title}:")
    rows = [(n, t) for n, t in names_and_types if include_hidden or not name_is_hidden(n)]
    # As ros2cli: one line per entry, and an empty line for an empty section.
    print(*[f"    {name}: {', '.join(types)}" for name, types in sorted(rows)], sep="\n")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graphview import absolute_name, open_graph

    full_name = absolute_name(args.node_name)
    with open_graph(args) as graph:
        matches = graph.wait_for_node(full_name, lookup_timeout(args))
        if not matches:
            return f"Unable to find node '{args.node_name}'"
        if len(matches) > 1:
            print(NONUNIQUE_WARNING.format(count=len(matches), name=full_name), file=sys.stderr)
        graph.settle()  # its endpoints are discovered with it; give them ros2cli's spin time
        node, ns = matches[0].name, matches[0].namespace
        sections = [(title, graph.names_and_types_by_node(kind, node, ns)) for title, kind in SECTIONS]
    print(full_name)
    for title, names_and_types in sections:
        _print_section(title, names_and_types, args.include_hidden)
    return None
