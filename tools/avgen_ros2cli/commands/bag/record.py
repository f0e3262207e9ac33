"""Record topics of the running graph into a rosbag2 bag (MCAP by default)"""

from __future__ import annotations

import argparse
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("topics", nargs="*", default=[], metavar="TOPIC", help="Topics to record.")
    parser.add_argument(
        "--topics", dest="more_topics", nargs="+", default=[], metavar="TOPIC", help="Topics to record (as TOPIC)."
    )
    parser.add_argument("-a", "--all", action="store_true", help="Record every topic (hidden topics excluded).")
    parser.add_argument(
        "--include-hidden-topics", action="store_true", help="With --all, also record hidden topics (names with '/_')."
    )
    parser.add_argument(
        "-o", "--output", help="Bag folder to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS in the current folder)."
    )
    parser.add_argument(
        "-s", "--storage", default="mcap", choices=["mcap", "sqlite3"], help="Storage of the bag (default: mcap)."
    )
    parser.add_argument(
        "--wait-for-topics",
        type=float,
        default=60.0,
        metavar="SECONDS",
        help="Fail when a named topic has no publisher after SECONDS (default 60; 0 waits forever).",
    )
    parser.add_argument(
        "--flush-interval",
        type=float,
        default=0.5,
        metavar="SECONDS",
        help="Seconds between flushes to disk: a killed recorder loses at most this much (default 0.5).",
    )
    parser.add_argument(
        "--flush-bytes",
        type=int,
        default=4 << 20,
        metavar="BYTES",
        help="Flush sooner once this many message bytes wait unflushed (default 4194304: 4 MiB).",
    )
    parser.add_argument(
        "-p", "--polling-interval", type=int, default=100, help="Milliseconds between queries for new topics."
    )
    parser.add_argument(
        "--max-duration", type=float, default=0.0, metavar="SECONDS", help="Stop after SECONDS (default: at Ctrl-C)."
    )
    parser.add_argument("--node-name", default="rosbag2_recorder", help="Name of the recorder node.")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.bag_transport import Recorder, RecordOptions
    from avgen_ros2cli.api.bags import BagError

    topics = list(args.topics) + list(args.more_topics)
    if not args.all and not topics:
        return "[ERROR] [ros2bag]: Need to specify at least one topic, or --all"
    if args.all and topics:
        return "[ERROR] [ros2bag]: Give either topics or --all, not both"
    if args.flush_interval <= 0 or args.polling_interval <= 0 or args.flush_bytes <= 0:
        return "[ERROR] [ros2bag]: --flush-interval, --flush-bytes and --polling-interval must be positive"
    options = RecordOptions(
        output=args.output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"),
        storage=args.storage,
        topics=topics,
        all_topics=args.all,
        include_hidden=args.include_hidden_topics,
        wait_for_topics=args.wait_for_topics,
        flush_interval=args.flush_interval,
        flush_bytes=args.flush_bytes,
        polling_interval=args.polling_interval / 1000.0,
        node_name=args.node_name,
        max_duration=args.max_duration,
    )
    try:
        Recorder(options).run()
    except BagError as exc:
        return f"[ERROR] [ros2bag]: {exc}"
    return None
