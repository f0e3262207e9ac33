"""Print a topic's type"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, lookup_timeout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("topic_name", help="Name of the ROS topic to get type (e.g. '/chatter')")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graphview import open_graph

    with open_graph(args) as graph:
        types = graph.wait_for_topic(graph.expand_topic(args.topic_name), lookup_timeout(args))
    if types is None:
        return f"Unknown topic '{args.topic_name}'"
    for name in types:
        print(name)
    return None
