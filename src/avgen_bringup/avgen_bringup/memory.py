"""Memory of a process tree over a run (ROS-free; the core of ``memory_profile``).

Linux's ``/proc/PID/status`` gives each process's resident set (VmRSS) and its peak (VmHWM).
A run samples them every second for every process under the command it started, labels each by
the node it runs (a restarted node keeps its label), and pairs the samples with the low-level
steps done so far, so that memory can be judged per 1,000 steps rather than per second: a leak
grows with the work done, and a flat line against steps is what bounded caches give.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

NODE_NAMES = ("sim_node", "occupancy_node", "acoustic_node", "planner_node", "policy_node", "navigator_node")
ACTIONS = re.compile(r"\bactions\s+(\d+)\b")  # the stack's and the benchmark's episode lines
MB = 1024.0 * 1024.0


def status(pid: int, proc: Path = Path("/proc")) -> tuple[float, float] | None:
    """(VmRSS, VmHWM) of ``pid`` in MB, or None if it has gone (or is a zombie without memory)."""
    try:
        text = (proc / str(pid) / "status").read_text()
    except OSError:
        return None
    values = dict(re.findall(r"^(VmRSS|VmHWM):\s+(\d+) kB", text, re.M))
    if "VmRSS" not in values:
        return None
    return int(values["VmRSS"]) / 1024.0, int(values.get("VmHWM", values["VmRSS"])) / 1024.0


def children(proc: Path = Path("/proc")) -> dict[int, list[int]]:
    """Parent pid -> child pids, of every process now."""
    out: dict[int, list[int]] = {}
    for d in proc.iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])  # the command name may hold spaces and ")"
        out.setdefault(ppid, []).append(int(d.name))
    return out


def label(cmdline: list[str], root: bool = False) -> str:
    """What a process is: the node it runs, ``main`` (the command started), else its program."""
    for arg in cmdline:
        base = os.path.basename(arg)
        if base in NODE_NAMES:
            return base
    if root:
        return "main"
    return os.path.basename(cmdline[0]) if cmdline else "?"


def cpu_seconds(pid: int, proc: Path = Path("/proc")) -> float | None:
    """User plus system CPU time of ``pid`` (all its threads: rclpy's and the middleware's), in
    seconds, or None if it has gone."""
    try:
        stat = (proc / str(pid) / "stat").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()  # fields 14 and 15 of proc(5), after the command name
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def tree_cpu_seconds(root: int, proc: Path = Path("/proc")) -> float:
    """:func:`cpu_seconds` summed over ``root`` and every process under it (a node under its
    ``ros2 run`` wrapper)."""
    return sum(cpu_seconds(pid, proc) or 0.0 for pid in descendants(root, children(proc)))


def descendants(root: int, tree: dict[int, list[int]]) -> list[int]:
    """``root`` and every process under it, from a :func:`children` map."""
    pids, todo = [], [root]
    while todo:
        pid = todo.pop()
        pids.append(pid)
        todo.extend(tree.get(pid, []))
    return pids


def cmdline(pid: int, proc: Path = Path("/proc")) -> list[str]:
    try:
        raw = (proc / str(pid) / "cmdline").read_bytes()
    except OSError:
        return []
    return [a.decode(errors="replace") for a in raw.split(b"\0") if a]


@dataclass
class Series:
    """One label's samples: (seconds, steps done, RSS MB); its peak from VmHWM."""

    t: list[float] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    rss: list[float] = field(default_factory=list)
    peak: float = 0.0
    pids: list[int] = field(default_factory=list)  # in start order: more than one is a restart

    def add(self, t: float, steps: int, rss: float, hwm: float, pids: list[int]) -> None:
        """A sample: ``rss`` summed over the label's processes now, ``hwm`` their peak."""
        self.t.append(t)
        self.steps.append(steps)
        self.rss.append(rss)
        self.peak = max(self.peak, hwm, rss)
        self.pids.extend(p for p in pids if p not in self.pids)


def slope_per_1000(steps: list[int], rss: list[float], after: int = 1000) -> float | None:
    """Least-squares growth of RSS, MB per 1,000 steps, over the samples past ``after`` steps
    (start-up, imports and the first scenes' caches come before); None without two step counts."""
    s = np.asarray(steps, dtype=np.float64)
    r = np.asarray(rss, dtype=np.float64)
    keep = s >= after
    if len(np.unique(s[keep])) < 2:
        return None
    return float(np.polyfit(s[keep], r[keep], 1)[0] * 1000.0)


def at_steps(series: Series, steps: int) -> float | None:
    """RSS of the first sample with at least ``steps`` steps done."""
    for s, r in zip(series.steps, series.rss, strict=True):
        if s >= steps:
            return r
    return None


def summarise(series: dict[str, Series], total_steps: int, after: int = 1000) -> dict:
    """Per label: peak, RSS at ``after`` steps and at the end, slope; and the totals."""
    nodes = {}
    for name, s in sorted(series.items()):
        slope = slope_per_1000(s.steps, s.rss, after)
        nodes[name] = {
            "peak_rss_mb": round(s.peak, 1),
            f"rss_at_{after}_steps_mb": None if at_steps(s, after) is None else round(at_steps(s, after), 1),
            "rss_end_mb": round(s.rss[-1], 1) if s.rss else None,
            "slope_mb_per_1000_steps": None if slope is None else round(slope, 2),
            "processes": len(s.pids),
            "samples": len(s.t),
        }
    return {
        "steps": total_steps,
        "nodes": nodes,
        "peak_rss_total_mb": round(sum(n["peak_rss_mb"] for n in nodes.values()), 1),
    }


def table(summary: dict) -> str:
    """The summary as a Markdown table."""
    after = next((k for n in summary["nodes"].values() for k in n if k.startswith("rss_at_")), "rss_at_1000_steps_mb")
    at = after.removeprefix("rss_at_").removesuffix("_steps_mb")
    lines = [
        f"| process | peak RSS MB | RSS at {at} steps MB | RSS at the end MB | MB per 1,000 steps | processes |",
        "|---|---|---|---|---|---|",
    ]
    for name, n in summary["nodes"].items():

        def cell(v) -> str:
            return "-" if v is None else f"{v}"

        lines.append(
            f"| {name} | {n['peak_rss_mb']} | {cell(n[after])} | {cell(n['rss_end_mb'])} | "
            f"{cell(n['slope_mb_per_1000_steps'])} | {n['processes']} |"
        )
    lines.append(f"| all | {summary['peak_rss_total_mb']} | | | | |")
    return "\n".join(lines) + f"\n\n{summary['steps']} low-level steps"


WRAPPER = "ros2 run wrappers"  # `ros2 run` waits on its node's process: counted apart from the nodes


def sample(root: int, t: float, steps: int, series: dict[str, Series], proc: Path = Path("/proc")) -> None:
    """One sample of every process under ``root`` into ``series`` (by label)."""
    tree = children(proc)
    pids = descendants(root, tree)
    labels = {pid: label(cmdline(pid, proc), pid == root) for pid in pids}
    groups: dict[str, list[tuple[int, float, float]]] = {}
    for pid in pids:
        mem = status(pid, proc)
        if mem is None:
            continue
        name = labels[pid]
        if name in NODE_NAMES and any(labels.get(c) == name for c in tree.get(pid, [])):
            name = WRAPPER
        groups.setdefault(name, []).append((pid, *mem))
    for name, procs in groups.items():
        rss = sum(p[1] for p in procs)
        hwm = procs[0][2] if len(procs) == 1 else max(rss, max(p[2] for p in procs))
        series.setdefault(name, Series()).add(t, steps, rss, hwm, [p[0] for p in procs])
