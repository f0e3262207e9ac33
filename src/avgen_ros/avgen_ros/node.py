"""Running a node: init, autostart, spin, clean shutdown on Ctrl-C, configuration errors as one
line; ``--help`` lists the node's parameters from their declarations."""

from __future__ import annotations

import array
import os
import re
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from avgen_common.errors import AvgenError
from avgen_ros.executor import spin


def run(make_node: Callable[..., Node], argv: list[str] | None = None, doc: str | None = None) -> int:
    """A node's ``main``: ``--help`` (``doc`` and the node's declared parameters), else init,
    autostart, spin until Ctrl-C; a configuration error is one line and exit status 1."""
    if doc is not None and cli_help(argv, doc, make_node):
        return 0
    rclpy.init(args=sys.argv if argv is None else argv)
    node = None
    try:
        node = make_node()
        if hasattr(node, "autostart_transitions"):  # a lifecycle node: configure + activate unless
            node.autostart_transitions()  # autostart is off
        spin(node)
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


_VALUES = re.compile(
    r"'[^']*'|-?(?:(?<![A-Za-z])|(?<=\dx))\d+(?:\.\d+)?(?:e[-+]?\d+)?|\bnan\b|-?\binf\b", re.IGNORECASE
)


def warning_cause(text: str) -> str:
    """A warning's cause: its text with the values (numbers, quoted strings) taken out, so that
    "depth image is 64x64" and "depth image is 65x64" are one cause, not one line each."""
    return _VALUES.sub("#", text)


class RateLimitedWarnings:
    """Warn about bad input without flooding the log: each cause (the text without its values,
    :func:`warning_cause`) at most once per ``period`` seconds, with a count of the repeats that
    were held back; :meth:`flush` reports the counts of causes that went quiet. At most
    ``MAX_CAUSES`` causes are remembered (the oldest is forgotten first)."""

    MAX_CAUSES = 256

    def __init__(self, node: Node, period: float = 5.0, count: Callable[[str], None] | None = None) -> None:
        self.logger = node.get_logger()
        self.period = period
        self.count = count  # told about every warning, held back or not (the node's diagnostics)
        self._last: dict[str, float] = {}
        self._held: dict[str, tuple[int, str]] = {}  # cause -> (repeats held back, the last text)
        if hasattr(node, "create_timer"):
            node.create_timer(period, self.flush, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def __call__(self, text: str) -> None:
        if self.count is not None:
            self.count(text)
        now = time.monotonic()
        cause = warning_cause(text)
        last = self._last.get(cause)
        if last is not None and now - last < self.period:
            self._held[cause] = (self._held.get(cause, (0, ""))[0] + 1, text)
            return
        held = self._held.pop(cause, (0, ""))[0]
        self._last.pop(cause, None)
        self._last[cause] = now  # insertion order = age
        while len(self._last) > self.MAX_CAUSES:
            del self._last[next(iter(self._last))]
        self.logger.warning(text + (f" ({held} more since the last report)" if held else ""))

    def flush(self) -> None:
        """Report the held-back repeats of causes quiet for a whole period (called periodically),
        so a burst's count is logged even when no further warning of its cause comes."""
        now = time.monotonic()
        for cause, (held, text) in list(self._held.items()):
            if now - self._last.get(cause, now) >= self.period:
                del self._held[cause]
                self._last[cause] = now
                self.logger.warning(f"{text} ({held} more since the last report)")
        for cause in [c for c in self._held if c not in self._last]:  # forgotten: nothing to wait for
            del self._held[cause]


BUILT_IN_PARAMETERS = ("use_sim_time", "start_type_description_service")  # rclpy's own


def parameter_help(node: Node) -> str:
    """The node's declared parameters, as ``--help`` prints them: name, type, default, range and
    description, from the same declarations ``ros2 param describe`` reads."""
    lines = []
    for name in sorted(n for n in node._parameters if n not in BUILT_IN_PARAMETERS):
        param = node.get_parameter(name)
        desc = node.describe_parameter(name)
        value = param.value
        if isinstance(value, str):
            shown = f'"{value}"'
        elif isinstance(value, (list, tuple, array.array)):
            shown = "[" + ", ".join(map(str, value)) + "]"
        else:
            shown = str(value)
        kind = param.type_.name.lower().replace("_array", "[]")
        extra = ""
        for r in (*desc.floating_point_range, *desc.integer_range):
            extra = f", range {r.from_value} .. {r.to_value}"
        lines.append(f"  {name} ({kind}, default {shown}{extra})")
        if desc.description:
            lines.append(f"      {desc.description}")
    return "\n".join(lines)


def cli_help(argv: list[str] | None, text: str, make_node: Callable[[], Node] | None = None) -> bool:
    """Print ``text`` and, given ``make_node``, the node's parameters for -h / --help (nodes take
    their settings as ROS parameters). Building the node only declares its parameters: lifecycle
    nodes load nothing before they are configured."""
    argv = sys.argv if argv is None else argv
    if "-h" not in argv[1:] and "--help" not in argv[1:]:
        return False
    prog = os.path.basename(argv[0]) if argv else "node"
    print(f"usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r FROM:=TO ...]]\n")
    print(text.strip() + "\n")
    if make_node is not None:
        context = rclpy.Context()
        rclpy.init(args=[], context=context)
        try:
            node = make_node(context=context)
            print(f"parameters (also: ros2 param describe /{node.get_name()} NAME):")
            print(parameter_help(node))
            node.destroy_node()
        finally:
            context.try_shutdown()
    return True
