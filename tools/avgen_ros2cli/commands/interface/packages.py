"""Output a list of packages that provide interfaces"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.interfaces import interfaces_by_package


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-m", "--only-msgs", action="store_true", help="Print out only the packages which provide messages"
    )
    parser.add_argument(
        "-s", "--only-srvs", action="store_true", help="Print out only the packages which provide services"
    )
    parser.add_argument(
        "-a", "--only-actions", action="store_true", help="Print out only the packages which provide actions"
    )


def main(args: argparse.Namespace) -> None:
    kinds = [k for flag, k in ((args.only_msgs, "msg"), (args.only_srvs, "srv"), (args.only_actions, "action")) if flag]
    packages: set[str] = set()
    for kind in kinds or [None]:
        packages.update(interfaces_by_package(kind))
    for name in sorted(packages):
        print(name)
