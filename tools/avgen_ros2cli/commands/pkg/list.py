"""Output a list of available packages"""

from __future__ import annotations

import argparse

from avgen_ros2cli.api.packages import package_names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    del parser


def main(args: argparse.Namespace) -> None:
    for name in package_names():
        print(name)
