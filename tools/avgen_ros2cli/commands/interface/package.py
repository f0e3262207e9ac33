"""Output a list of available interface types within one package"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.interfaces import interfaces_by_package


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("package_name", help="Package name")


def main(args: argparse.Namespace) -> str | None:
    try:
        found = interfaces_by_package(None, [args.package_name])
    except LookupError as exc:
        return str(exc)
    for name in found.get(args.package_name, []):
        print(f"{args.package_name}/{name}")
    return None
