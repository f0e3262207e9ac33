"""The supervisor's restart policy (ROS-free: the 'nodes' are shell commands)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from avgen_bringup.supervisor import NodeSpec, Supervisor


@dataclass
class Shell(NodeSpec):
    script: str = "exit 3"

    def command(self) -> list[str]:
        return ["sh", "-c", self.script]


def run_until(sup: Supervisor, done, timeout: float = 20.0) -> list[str]:
    events: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not done(events):
        events += sup.poll()
        time.sleep(0.01)
    return events


def test_a_crash_loop_is_given_up_after_max_restarts(tmp_path: Path) -> None:
    sup = Supervisor([Shell("n", "p", "e")], tmp_path, max_restarts=3, backoff=0.01, window=30.0)
    sup.start()
    try:
        events = run_until(sup, lambda ev: any("not restarting" in e for e in ev))
    finally:
        sup.stop(grace=1.0)
    assert sum(e.startswith("n: restarted") for e in events) == 3
    assert any("not restarting (died 4 times within 30 s of starting)" in e for e in events), events
    assert "exited with code 3" in events[-1]


def test_a_node_that_ran_a_while_before_dying_is_always_restarted(tmp_path: Path) -> None:
    """Killed now and then over a long run (each time after running longer than the window):
    restarted every time, each after the first backoff, never given up."""
    sup = Supervisor([Shell("n", "p", "e", script="sleep 0.3; exit 1")], tmp_path, max_restarts=2, backoff=0.01)
    sup.window = 0.2
    sup.start()
    try:
        events = run_until(sup, lambda ev: sum(e.startswith("n: restarted") for e in ev) >= 5)
    finally:
        sup.stop(grace=1.0)
    assert sum(e.startswith("n: restarted") for e in events) >= 5, events
    assert not any("not restarting" in e for e in events), events
    assert all("restarting in 0 s" in e for e in events if "exited" in e), events
    assert any(e == "n: restarted (restart 5)" for e in events), events
