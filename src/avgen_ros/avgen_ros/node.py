"""Running a node: init, spin, clean shutdown on Ctrl-C, configuration errors as one line."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from avgen_common.errors import AvgenError


def run(make_node: Callable[[], Node], argv: list[str] | None = None) -> int:
    rclpy.init(args=sys.argv if argv is None else argv)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # SIGINT's deferred handler shuts the context down asynchronously; when that lands while the
        # executor builds its wait set, rclpy raises this instead of ExternalShutdownException (a
        # known race, ros2/ros2cli#854). After a shutdown it is a clean stop; otherwise a real error.
        if rclpy.ok():
            raise
    except AvgenError as exc:
        name = node.get_name() if node is not None else "node"
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        except KeyboardInterrupt:  # a second Ctrl-C during shutdown: we are stopping anyway
            pass
    return 0


class RateLimitedWarnings:
    """Warn about bad input without flooding the log: each distinct message at most once per
    ``period`` seconds, with a count of the repeats that were held back."""

    def __init__(self, node: Node, period: float = 5.0) -> None:
        self.logger = node.get_logger()
        self.period = period
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def __call__(self, text: str) -> None:
        import time

        now = time.monotonic()
        last = self._last.get(text)
        if last is not None and now - last < self.period:
            self._held[text] = self._held.get(text, 0) + 1
            return
        held = self._held.pop(text, 0)
        self._last[text] = now
        self.logger.warning(text + (f" ({held} more since the last report)" if held else ""))


def cli_help(argv: list[str] | None, text: str) -> bool:
    """Print ``text`` for -h / --help (nodes take their settings as ROS parameters)."""
    argv = sys.argv if argv is None else argv
    if "-h" in argv[1:] or "--help" in argv[1:]:
        prog = os.path.basename(argv[0]) if argv else "node"
        print(f"usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r FROM:=TO ...]]\n")
        print(text.strip() + "\n")
        return True
    return False
