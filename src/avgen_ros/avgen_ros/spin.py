"""Waiting on a condition while an executor spins: the one wait every client of the graph uses
(the stack, the replay driver, the monitor, tests), bounded and never a fixed sleep."""

from __future__ import annotations

import time
from collections.abc import Callable


def spin_until(
    executor, condition: Callable[[], bool], timeout: float, tick: Callable[[], None] | None = None, step: float = 0.05
) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` seconds pass; ``tick()`` runs
    between spins (a supervisor's poll, a Ctrl-C check). Returns ``condition()``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=step)
        if tick is not None:
            tick()
    return condition()
