"""A node's health as /diagnostics reports it (ROS-free): per input topic the message rate and
the callback latency over the last window, and the warnings (each a dropped input or a lost
step: bad messages, wrong encodings, stamps out of order), counted by cause. The lifecycle node
base feeds it and publishes :meth:`NodeHealth.report` as a ``diagnostic_msgs/DiagnosticStatus``."""

from __future__ import annotations

from dataclasses import dataclass, field

OK, WARN, ERROR, STALE = 0, 1, 2, 3  # diagnostic_msgs/DiagnosticStatus levels


@dataclass
class _Topic:
    total: int = 0
    count: int = 0  # in the current window
    busy: float = 0.0  # seconds spent in callbacks in the current window
    worst: float = 0.0


@dataclass
class Report:
    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


class NodeHealth:
    """Counters of one node; :meth:`report` closes the window it describes."""

    MAX_CAUSES = 64

    def __init__(self, now: float) -> None:
        self.topics: dict[str, _Topic] = {}
        self.refused_total = 0
        self.refused_window = 0
        self.causes: dict[str, int] = {}
        self.window_start = now

    def message(self, topic: str, seconds: float) -> None:
        """A message of ``topic`` was handled in ``seconds``."""
        t = self.topics.setdefault(topic, _Topic())
        t.total += 1
        t.count += 1
        t.busy += seconds
        t.worst = max(t.worst, seconds)

    def refused(self, cause: str) -> None:
        """An input was dropped or refused (``cause``: the warning's text)."""
        self.refused_total += 1
        self.refused_window += 1
        if cause not in self.causes and len(self.causes) >= self.MAX_CAUSES:
            cause = "(other causes)"  # bounded: causes with values in them must not grow memory
        self.causes[cause] = self.causes.get(cause, 0) + 1

    def report(self, now: float, state: str, failure: str = "", extra: dict | None = None) -> Report:
        span = max(now - self.window_start, 1e-9)
        values = {"state": state}
        for name, t in sorted(self.topics.items()):
            values[f"{name} rate Hz"] = f"{t.count / span:.1f}"
            mean = 1e3 * t.busy / t.count if t.count else 0.0
            values[f"{name} latency ms"] = f"{mean:.2f} mean, {1e3 * t.worst:.2f} max"
            values[f"{name} messages"] = str(t.total)
            t.count, t.busy, t.worst = 0, 0.0, 0.0
        values["warnings"] = str(self.refused_total)  # each names a dropped input or a lost step
        if self.causes:
            cause, n = max(self.causes.items(), key=lambda kv: kv[1])
            values["most frequent warning"] = f"{n} x {cause}"
        for k, v in (extra or {}).items():
            values[k] = str(v)
        if failure:
            level, message = ERROR, failure
        elif state != "active":
            level, message = OK, state
        elif self.refused_window:
            level, message = WARN, f"{self.refused_window} warnings (dropped inputs) in the last {span:.1f} s"
        else:
            level, message = OK, "active"
        self.refused_window = 0
        self.window_start = now
        return Report(level, message, values)
