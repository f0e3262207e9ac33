"""Stop the daemon if it is running"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def main(args: argparse.Namespace) -> None:
    from avgen_ros2cli.api import daemon

    # RuntimeError('Timed out waiting for daemon to shutdown') is printed as the error, as ros2cli's.
    print(
        "The daemon has been stopped" if daemon.shutdown(timeout=daemon.STOP_TIMEOUT) else "The daemon is not running"
    )
