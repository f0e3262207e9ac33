"""Start the daemon if it isn't running"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--debug", "-d", action="store_true", help="Print debug messages")


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api import daemon

    try:
        started = daemon.spawn(timeout=daemon.START_TIMEOUT, debug=args.debug)
    except daemon.DaemonUnavailable as exc:
        return f"Failed to start the daemon: {exc}"
    print("The daemon has been started" if started else "The daemon is already running")
    return None
