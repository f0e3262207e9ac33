"""Running the node graph as separate processes, ROS-free: start each node exactly as a user
does (``ros2 run <package> <executable>``), restart one that dies (with backoff, saying why),
stop all cleanly (SIGINT, then SIGKILL after a grace period). launch / launch_ros are not
available from PyPI, so this is the small part of them the stack needs.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger("avgen.stack")


def ros2_command() -> str:
    """The ``ros2`` on PATH (a real ros2cli if there is one), else the workspace's."""
    found = shutil.which("ros2")
    if found:
        return found
    return str(Path(__file__).resolve().parents[3] / "tools" / "bin" / "ros2")


def describe_exit(code: int) -> str:
    """Why a node process ended. ``ros2 run`` passes a killed child's status on as
    ``sys.exit(-signal)`` (exit status 256 - N), a shell as 128 + N; both name the signal."""
    for number in (-code, 256 - code, code - 128):
        if code != 0 and 0 < number < 65:
            try:
                name = signal.Signals(number).name
            except ValueError:
                continue
            return f"killed by signal {name}" if number == -code else f"killed by signal {name} (exit status {code})"
    return f"exited with code {code}"


@dataclass
class NodeSpec:
    name: str
    package: str
    executable: str
    params_file: str | None = None
    parameters: dict = field(default_factory=dict)

    def command(self) -> list[str]:
        cmd = [ros2_command(), "run", self.package, self.executable, "--ros-args"]
        if self.params_file:
            cmd += ["--params-file", self.params_file]
        for key, value in self.parameters.items():
            cmd += ["-p", f"{key}:={value}"]
        return cmd


@dataclass
class _Proc:
    spec: NodeSpec
    popen: subprocess.Popen | None = None
    restarts: int = 0  # deaths in a row, each within the window of the previous start
    total: int = 0  # restarts over the whole run
    next_start: float = 0.0
    started: float = 0.0  # time.monotonic() of the current process's start
    log_file: object = None


class Supervisor:
    """The node processes. A node that dies is restarted after a backoff that doubles with each
    death within ``window`` seconds of the previous one; after ``max_restarts`` such deaths in a
    row it is given up. A node that ran ``window`` seconds before dying starts afresh (1 s, count
    1): over a long run a node killed now and then is always restarted, a crash loop is not."""

    def __init__(
        self,
        nodes: list[NodeSpec],
        log_dir: Path,
        max_restarts: int = 5,
        backoff: float = 1.0,
        window: float = 30.0,
    ) -> None:
        self.procs = {n.name: _Proc(n) for n in nodes}
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.max_restarts, self.backoff, self.window = max_restarts, backoff, window
        self.events: list[str] = []

    def _start(self, p: _Proc) -> None:
        if p.log_file is None:
            p.log_file = open(self.log_dir / f"{p.spec.name}.log", "a")  # noqa: SIM115 - closed in stop()
        p.popen = subprocess.Popen(
            p.spec.command(), stdout=p.log_file, stderr=subprocess.STDOUT, start_new_session=True, env=os.environ.copy()
        )
        p.started = time.monotonic()

    def start(self) -> None:
        for p in self.procs.values():
            self._start(p)

    def pid(self, name: str) -> int | None:
        p = self.procs[name].popen
        return p.pid if p is not None and p.poll() is None else None

    def kill(self, name: str) -> bool:
        """SIGKILL a node's process group (a stuck node); :meth:`poll` then restarts it. Returns
        whether it was running."""
        p = self.procs[name].popen
        if p is None or p.poll() is not None:
            return False
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        return True

    def poll(self) -> list[str]:
        """Restart nodes that died (after a backoff that doubles per restart). Returns events."""
        now = time.monotonic()
        events = []
        for name, p in self.procs.items():
            if p.popen is None:
                if now >= p.next_start:
                    self._start(p)
                    p.total += 1
                    events.append(f"{name}: restarted (restart {p.total})")
                continue
            code = p.popen.poll()
            if code is None:
                continue
            why = describe_exit(code)
            tail = self._log_tail(name)
            p.popen = None
            if now - p.started >= self.window:
                p.restarts = 0  # it ran a while: a new fault, not a crash loop
            if p.restarts >= self.max_restarts:
                events.append(
                    f"{name}: {why}; not restarting (died {p.restarts + 1} times within {self.window:g} s of "
                    f"starting){tail}"
                )
                p.next_start = float("inf")
                continue
            p.restarts += 1
            delay = self.backoff * 2 ** (p.restarts - 1)
            p.next_start = now + delay
            events.append(f"{name}: {why}; restarting in {delay:.0f} s{tail}")
        self.events += events
        for e in events:
            log.warning(e)
        return events

    def _log_tail(self, name: str) -> str:
        try:
            lines = (self.log_dir / f"{name}.log").read_text().strip().splitlines()
        except OSError:
            return ""
        errors = [line for line in lines[-20:] if "error" in line.lower() or "Error" in line]
        return f" (last error: {errors[-1][:200]})" if errors else ""

    def stop(self, grace: float = 10.0) -> None:
        running = [p for p in self.procs.values() if p.popen is not None and p.popen.poll() is None]
        for p in running:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.popen.pid, signal.SIGINT)
        deadline = time.monotonic() + grace
        for p in running:
            try:
                p.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.popen.pid, signal.SIGKILL)
                p.popen.wait()
        for p in self.procs.values():
            if p.log_file is not None:
                p.log_file.close()
                p.log_file = None
