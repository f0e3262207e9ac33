"""Output the prefix path of a package"""

from __future__ import annotations

import argparse
import os

from avgen_ros2cli.api.packages import prefix_of


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("package_name", help="The package name")
    parser.add_argument("--share", action="store_true", help="Show share directory for the package")


def main(args: argparse.Namespace) -> str | None:
    prefix = prefix_of(args.package_name)
    if prefix is None:
        return "Package not found"
    print(os.path.join(prefix, "share", args.package_name) if args.share else prefix)
    return None
