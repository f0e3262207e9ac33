"""Output a list of available topics of a given type"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("topic_type", help="Name of the ROS topic type to filter for (e.g. 'std_msgs/msg/String')")
    parser.add_argument(
        "-c", "--count-topics", action="store_true", help="Only display the number of topics discovered"
    )
    parser.add_argument("--include-hidden-topics", action="store_true", help="Consider hidden topics as well")


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api.graphview import open_graph

    with open_graph(args) as graph:
        graph.discover(args)
        topics = [n for n, types in graph.topic_names_and_types(args.include_hidden_topics) if args.topic_type in types]
    if args.count_topics:
        print(len(topics))
    else:
        for name in topics:
            print(name)
