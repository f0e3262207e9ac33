"""Run a package specific executable"""

from __future__ import annotations

import argparse
import shlex
import signal
import subprocess

from avgen_ros2cli.api.packages import MultipleExecutables, PackageNotFound, executable_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--prefix",
        help="Prefix command, which should go before the executable. Command must be wrapped in "
        "quotes if it contains spaces (e.g. --prefix 'gdb -ex run --args').",
    )
    parser.add_argument("package_name", help="Name of the ROS package")
    parser.add_argument("executable_name", help="Name of the executable")
    parser.add_argument("argv", nargs=argparse.REMAINDER, help="Pass arbitrary arguments to the executable")


def main(args: argparse.Namespace) -> int | str:
    try:
        path = executable_path(args.package_name, args.executable_name)
    except PackageNotFound:
        raise RuntimeError(f"Package '{args.package_name}' not found") from None
    except MultipleExecutables as exc:
        raise RuntimeError("Multiple executables found:" + "".join(f"\n- {p}" for p in exc.paths)) from None
    if path is None:
        return "No executable found"
    cmd = (shlex.split(args.prefix) if args.prefix else []) + [path] + list(args.argv)
    process = subprocess.Popen(cmd)

    def forward(signum: int, _frame) -> None:
        # `kill <pid of ros2 run>` (SIGTERM) or a closed terminal (SIGHUP) reaches only this
        # process: pass it on, or the executable (a node, a training run) is left running alone.
        if process.poll() is None:
            process.send_signal(signum)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, forward)
    while True:
        try:
            code = process.wait()
        except KeyboardInterrupt:
            # As ros2cli: the child got the same SIGINT (same process group); do not send it a
            # second one, which would interrupt its clean shutdown. Wait until it has finished.
            continue
        return 128 - code if code < 0 else code  # killed by signal N: exit status 128 + N, as a shell reports
