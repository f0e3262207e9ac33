"""List all interface types available"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.interfaces import interfaces_by_package


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-m", "--only-msgs", action="store_true", help="Print out only the message types")
    parser.add_argument("-s", "--only-srvs", action="store_true", help="Print out only the service types")
    parser.add_argument("-a", "--only-actions", action="store_true", help="Print out only the action types")


def _print(title: str, kind: str) -> None:
    print(f"{title}:")
    for package, names in sorted(interfaces_by_package(kind).items()):
        for name in names:
            print(f"    {package}/{name}")


def main(args: argparse.Namespace) -> None:
    wanted = [
        (args.only_msgs, "Messages", "msg"),
        (args.only_srvs, "Services", "srv"),
        (args.only_actions, "Actions", "action"),
    ]
    selected = [w for w in wanted if w[0]] or wanted
    for _, title, kind in selected:
        _print(title, kind)
