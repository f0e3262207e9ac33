"""Helpers for tests that run ROS node processes on this test process's isolated domain.

Every wait is on a condition with a timeout (discovery, a message, a process state), never a
fixed sleep.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

ROOT = Path(__file__).resolve().parents[1]
ROS2 = ROOT / "tools" / "bin" / "ros2"
CONFIG = ROOT / "install" / "avgen_bringup" / "share" / "avgen_bringup" / "config"


class LoggedProcess:
    """A command in its own process group, its output in a log file (read back on failures)."""

    def __init__(self, args: list[str], log_path: Path) -> None:
        self.log_path = log_path
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGINT) -> int:
        """``sig`` to the whole group (as Ctrl-C), SIGKILL after ``timeout`` s; the exit code."""
        if self.alive():
            os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


class NodeProcess(LoggedProcess):
    """A node started exactly as a user does: ``ros2 run <pkg> <exe> --ros-args ...``."""

    def __init__(
        self, package: str, executable: str, *ros_args: str, params: bool = True, log_dir: Path | None = None
    ) -> None:
        args = [str(ROS2), "run", package, executable, "--ros-args"]
        if params and (CONFIG / f"{executable}.yaml").exists():
            args += ["--params-file", str(CONFIG / f"{executable}.yaml")]
        args += list(ros_args)
        self.name = executable
        super().__init__(args, (log_dir or Path("/tmp")) / f"{executable}-{os.getpid()}-{time.monotonic_ns()}.log")


class Probe:
    """An rclpy node of the test process with its own context and executor."""

    def __init__(self, name: str = "probe", use_sim_time: bool = False) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(
            name,
            context=self.context,
            parameter_overrides=[rclpy.parameter.Parameter("use_sim_time", value=use_sim_time)],
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, condition: Callable[[], bool], timeout: float, step: float = 0.02) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=step)
        return condition()

    def wait_for_subscribers(self, publisher, count: int = 1, timeout: float = 30.0) -> None:
        if not self.spin_until(lambda: publisher.get_subscription_count() >= count, timeout):
            raise TimeoutError(f"no subscriber on {publisher.topic_name} within {timeout} s")

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 30.0) -> None:
        if not self.spin_until(lambda: self.node.count_publishers(topic) >= count, timeout):
            raise TimeoutError(f"no publisher on {topic} within {timeout} s")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
