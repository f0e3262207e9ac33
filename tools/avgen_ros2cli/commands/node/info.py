"""Output information about a node"""

from __future__ import annotations

import argparse
import sys

from avgen_ros2cli.api.options import add_node_arguments, lookup_timeout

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


def _hidden(name: str) -> bool:
    """rclpy's topic_or_service_is_hidden: some part of the name starts with '_'."""
    return any(part.startswith("_") for part in name.split("/"))


def _print_section(title: str, names_and_types: list[tuple[str, list[str]]], include_hidden: bool) -> None:
    print(f"  {title}:")
    rows = [(n, t) for n, t in names_and_types if include_hidden or not _hidden(n)]
    # As ros2cli: one line per entry, and an empty line for an empty section.
    print(*[f"    {name}: {', '.join(types)}" for name, types in sorted(rows)], sep="\n")


def main(args: argparse.Namespace) -> str | None:
    from rclpy.action.graph import get_action_client_names_and_types_by_node as action_clients
    from rclpy.action.graph import get_action_server_names_and_types_by_node as action_servers

    from avgen_ros2cli.api.graph import CliNode, absolute_name

    full_name = absolute_name(args.node_name)
    with CliNode(args) as cli:
        matches = cli.wait_for_node(full_name, lookup_timeout(args))
        if not matches:
            return f"Unable to find node '{args.node_name}'"
        if len(matches) > 1:
            print(NONUNIQUE_WARNING.format(count=len(matches), name=full_name), file=sys.stderr)
        cli.settle()  # its endpoints are discovered with it; give them ros2cli's spin time
        node, ns = matches[0].name, matches[0].namespace
        hidden = args.include_hidden
        print(full_name)
        _print_section("Subscribers", cli.node.get_subscriber_names_and_types_by_node(node, ns), hidden)
        _print_section("Publishers", cli.node.get_publisher_names_and_types_by_node(node, ns), hidden)
        _print_section("Service Servers", cli.node.get_service_names_and_types_by_node(node, ns), hidden)
        _print_section("Service Clients", cli.node.get_client_names_and_types_by_node(node, ns), hidden)
        _print_section("Action Servers", action_servers(cli.node, node, ns), hidden)
        _print_section("Action Clients", action_clients(cli.node, node, ns), hidden)
    return None
