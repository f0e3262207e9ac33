"""Output the status of the daemon"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api import daemon

    print("The daemon is running" if daemon.is_running() else "The daemon is not running")
