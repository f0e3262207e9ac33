"""Print information about a topic"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments, lookup_timeout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("topic_name", help="Name of the ROS topic to get info (e.g. '/chatter')")
    parser.add_argument(
        "--verbose",
        "-v",
        action="store_true",
        help="Prints detailed information like the node name, node namespace, topic type, topic type hash, GUID, "
        "and QoS Profile of the publishers and subscribers to this topic",
    )


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graphview import open_graph

    with open_graph(args) as graph:
        topic = graph.expand_topic(args.topic_name)
        types = graph.wait_for_topic(topic, lookup_timeout(args))
        if types is None:
            return f"Unknown topic '{args.topic_name}'"
        graph.settle()
        if args.verbose:  # an endpoint's node name arrives a moment after the endpoint itself
            graph.wait_for_endpoint_names(topic, lookup_timeout(args))
        end = "\n\n" if args.verbose else "\n"
        print(f"Type: {types[0] if len(types) == 1 else types}", end=end)
        print(f"Publisher count: {graph.count_publishers(topic)}", end=end)
        if args.verbose:
            for endpoint in graph.endpoints(topic, publishers=True):
                print(endpoint.text, end=end)
        print(f"Subscription count: {graph.count_subscribers(topic)}", end=end)
        if args.verbose:
            for endpoint in graph.endpoints(topic, publishers=False):
                print(endpoint.text, end=end)
    return None
