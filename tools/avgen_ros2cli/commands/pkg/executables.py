"""Output a list of package specific executables"""

from __future__ import annotations

import argparse
import os

from avgen_ros2cli.api.packages import PackageNotFound, executable_paths, package_names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("package_name", nargs="?", help="The package name")
    parser.add_argument("--full-path", action="store_true", default=False, help="Show full path of each executable")


def main(args: argparse.Namespace) -> None:
    names = [args.package_name] if args.package_name else package_names()
    for name in sorted(names):
        try:
            paths = executable_paths(name)
        except PackageNotFound:
            raise RuntimeError(f"Package '{name}' not found") from None
        for path in sorted(paths):
            print(path if args.full_path else f"{name} {os.path.basename(path)}")
