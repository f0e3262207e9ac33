"""Print the graph's health from /diagnostics as a live table, one row per node.

  ros2 run avgen_bringup monitor            # refreshes every second until Ctrl-C
  ros2 run avgen_bringup monitor --once     # one table once every node has reported

Each AV-GeN node reports every second (avgen_ros.lifecycle): its lifecycle state and level, the
message rate and callback latency of each input topic, the warnings it gave (each a dropped
input or a lost step) and node-specific values (episode and step, decisions, cache sizes). The
table shows per node the level, the message, its busiest input with rate and latency, the
warnings, and the node's own values.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from avgen_ros import qos
from avgen_ros.executor import make_executor
from avgen_sim.cli import tool

LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
PER_TOPIC = (" rate Hz", " latency ms", " messages")


def row(status) -> dict[str, str]:
    """One node's table row from its DiagnosticStatus."""
    values = {kv.key: kv.value for kv in status.values}
    level = status.level[0] if isinstance(status.level, (bytes, bytearray)) else int(status.level)
    rates = {k[: -len(" rate Hz")]: float(v) for k, v in values.items() if k.endswith(" rate Hz")}
    busiest = max(rates, key=rates.get) if rates else ""
    own = {k: v for k, v in values.items() if not k.endswith(PER_TOPIC) and k not in ("state", "warnings")}
    return {
        "node": status.name,
        "level": LEVELS.get(level, str(level)),
        "message": status.message,
        "input": f"{busiest} {rates[busiest]:.1f} Hz, {values[busiest + ' latency ms']}" if busiest else "-",
        "warnings": values.get("warnings", "0"),
        "values": "; ".join(f"{k}: {v}" for k, v in own.items()) or "-",
    }


def table(rows: list[dict[str, str]]) -> str:
    """The rows as an aligned plain-text table (the last column is not padded)."""
    cols = ["node", "level", "message", "input", "warnings", "values"]
    if not rows:
        return "no node has reported on /diagnostics yet"
    width = {c: max(len(c), *(len(r[c]) for r in rows)) for c in cols[:-1]}
    lines = ["  ".join(c.ljust(width[c]) for c in cols[:-1]) + "  values"]
    for r in sorted(rows, key=lambda r: r["node"]):
        lines.append("  ".join(r[c].ljust(width[c]) for c in cols[:-1]) + "  " + r["values"])
    return "\n".join(lines)


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_bringup monitor", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--once", action="store_true", help="print one table and exit")
    p.add_argument(
        "--nodes", type=int, default=0, help="with --once: wait until this many nodes have reported (default: 1)"
    )
    p.add_argument("--timeout", type=float, default=10.0, help="with --once: wall seconds to wait (default 10)")
    p.add_argument("--period", type=float, default=1.0, help="seconds between two tables (default 1)")
    args = p.parse_args(argv)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("avgen_monitor", context=context)
    executor = make_executor(context=context)
    executor.add_node(node)
    latest: dict[str, dict[str, str]] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            latest[status.name] = row(status)

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, qos.COMMAND)
    try:
        if args.once:
            deadline = time.monotonic() + args.timeout
            while time.monotonic() < deadline and len(latest) < max(1, args.nodes):
                executor.spin_once(timeout_sec=0.05)
            print(table(list(latest.values())))
            return 0 if len(latest) >= max(1, args.nodes) else 1
        while True:
            end = time.monotonic() + args.period
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            text = table(list(latest.values()))
            if sys.stdout.isatty():
                print("\x1b[2J\x1b[H", end="")  # clear the screen, as `watch` does
            print(f"{time.strftime('%H:%M:%S')}  /diagnostics\n{text}\n", flush=True)
    except KeyboardInterrupt:
        return 0
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
