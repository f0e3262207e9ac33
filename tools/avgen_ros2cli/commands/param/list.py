"""Output a list of available parameters"""

from __future__ import annotations

import argparse
import contextlib
import re
import sys

from avgen_ros2cli.api.options import (
    LOOKUP_TIMEOUT,
    add_node_arguments,
    add_node_name_arguments,
    lookup_timeout,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    add_node_name_arguments(parser, optional=True)
    parser.add_argument(
        "--filter",
        nargs=1,
        help="Only parameters matching the regex expression will be showed. Supports `re` regex syntax.",
    )
    parser.add_argument(
        "--param-prefixes", nargs="+", default=[], help="Only list parameters with the provided prefixes"
    )
    parser.add_argument("--param-type", action="store_true", help="Print parameter types with parameter names")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graph import CliNode, NodeName
    from avgen_ros2cli.api.graphview import open_graph
    from avgen_ros2cli.api.params import TYPE_NAMES, describe_parameters, find_node, list_parameters

    pattern = re.compile(args.filter[0]) if args.filter else None
    with contextlib.ExitStack() as stack:
        if args.node_name:
            cli = stack.enter_context(CliNode(args))
            nodes = [find_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))]
        else:
            graph = stack.enter_context(open_graph(args))  # the daemon's graph, or a CliNode
            graph.discover(args)

            def with_services() -> list[NodeName]:
                services = graph.service_names()
                found = graph.node_names(include_hidden=args.include_hidden_nodes)
                return [n for n in found if f"{n.full_name}/list_parameters" in services]

            # A node's services are discovered shortly after the node: wait (bounded) until every
            # node has them. As ros2param, nodes without parameter services are left out.
            graph.spin_until(
                lambda: len(with_services()) == len(graph.node_names(args.include_hidden_nodes)),
                LOOKUP_TIMEOUT,
            )
            nodes = with_services()
            # The calls need a node of this command's own (it waits for each node's services).
            cli = graph if isinstance(graph, CliNode) else stack.enter_context(CliNode(args))
        for node in sorted(set(nodes), key=lambda n: n.full_name):
            try:
                names = sorted(list_parameters(cli, node.full_name, args.param_prefixes))
            except RuntimeError as exc:
                if args.node_name:
                    raise
                print(f"Exception while calling service of node '{node.full_name}': {exc}", file=sys.stderr)
                continue
            if pattern is not None:
                names = [n for n in names if pattern.match(n)]
            if not args.node_name and names:
                print(f"{node.full_name}:")
            types = {}
            if args.param_type and names:
                for descriptor in describe_parameters(cli, node.full_name, names):
                    types[descriptor.name] = TYPE_NAMES.get(descriptor.type, "unknown")
            for name in names:
                print(f"  {name} (type: {types[name]})" if args.param_type else f"  {name}")
    return None
