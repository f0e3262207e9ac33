"""Print a bag's files, duration, message counts and topics"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag_path", help="Bag to open (a bag folder, or one .mcap / .db3 file).")
    parser.add_argument(
        "-s", "--storage", default="", choices=["", "mcap", "sqlite3"], help="Storage of the bag (detected by default)."
    )
    parser.add_argument("-t", "--topic-name", action="store_true", help="Only display topic names.")
    parser.add_argument(
        "--sort", default="name", choices=["name", "type", "count"], help="Order of the topics (default: name)."
    )


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.bags import Bag, BagError, format_info, is_service_event

    try:
        with Bag(args.bag_path) as bag:
            info = bag.info
    except BagError as exc:
        return f"[ERROR] [ros2bag]: {exc}"
    if args.storage and args.storage != info.storage_id:
        return f"[ERROR] [ros2bag]: '{args.bag_path}' is a {info.storage_id} bag, not {args.storage}"
    for warning in info.warnings:
        print(f"[WARN] [ros2bag]: {warning}", file=sys.stderr)
    if args.topic_name:
        for topic in sorted(info.topics, key=lambda t: t.name):
            if not is_service_event(topic.name, topic.type):
                print(topic.name)
        return None
    print(format_info(info, args.sort))
    return None
