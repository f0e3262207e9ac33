"""Output a list of available topics"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.options import add_node_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    parser.add_argument("-t", "--show-types", action="store_true", help="Additionally show the topic type")
    parser.add_argument(
        "-c", "--count-topics", action="store_true", help="Only display the number of topics discovered"
    )
    parser.add_argument("--include-hidden-topics", action="store_true", help="Consider hidden topics as well")
    parser.add_argument("-v", "--verbose", action="store_true", help="List full details about each topic")


def _print_endpoints(rows: list[tuple[str, list[str], int, int]], publishers: bool) -> None:
    print("\n" + ("Published" if publishers else "Subscribed") + " topics:")
    kind = "publisher" if publishers else "subscriber"
    for name, types, n_pub, n_sub in rows:
        count = n_pub if publishers else n_sub
        if count:
            print(f" * {name} [{', '.join(types)}] {count} {kind}{'s' if count > 1 else ''}")


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api.graphview import open_graph

    with open_graph(args) as graph:
        graph.discover(args)
        topics = graph.topic_names_and_types(include_hidden=args.include_hidden_topics)
        counts = graph.topic_counts([name for name, _ in topics]) if args.verbose else [(0, 0)] * len(topics)
        rows = [(name, types, n_pub, n_sub) for (name, types), (n_pub, n_sub) in zip(topics, counts, strict=True)]
    if args.count_topics:
        print(len(rows))
    elif args.verbose:
        _print_endpoints(rows, publishers=True)
        _print_endpoints(rows, publishers=False)
    else:
        for name, types, _, _ in rows:
            print(f"{name} [{', '.join(types)}]" if args.show_types else name)
