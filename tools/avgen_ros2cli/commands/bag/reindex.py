"""Rebuild a bag's metadata.yaml from its files (and repair an MCAP file a killed recorder left)"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag_path", help="Bag folder to reindex.")
    parser.add_argument(
        "-s", "--storage", default="", choices=["", "mcap", "sqlite3"], help="Storage of the bag (detected by default)."
    )


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.bags import BagError, reindex

    try:
        info, repaired = reindex(args.bag_path)
    except BagError as exc:
        return f"[ERROR] [ros2bag]: {exc}"
    for line in repaired:
        print(f"[INFO] [ros2bag]: {line}")
    print(
        f"[INFO] [ros2bag]: Reindexed '{args.bag_path}': {info.message_count} messages on "
        f"{len(info.topics)} topics, metadata.yaml written"
    )
    return None
