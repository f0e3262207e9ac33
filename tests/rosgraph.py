"""Helpers for tests that run ROS node processes on this test process's isolated domain.

Node processes (``NodeProcess``), nodes of the test process (``Probe``, ``SpunPeer``), the
workspace's ``ros2`` command run as a user runs it (``ros2``, ``ros2_all``, ``Streaming``), a
daemon of its own for a test module or test (``isolated_daemon``, ``daemon_fixture``) and a fixture
of a peer (``peer_fixture``). Every wait is on a condition with a timeout (discovery, a message, a
process state), never a fixed sleep.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node

from avgen_ros.spin import spin_until

ROOT = Path(__file__).resolve().parents[1]
ROS2 = ROOT / "tools" / "bin" / "ros2"
CONFIG = ROOT / "install" / "avgen_bringup" / "share" / "avgen_bringup" / "config"
DAEMON_SERVER = "avgen_ros2cli.api.daemon_server"  # the daemon's module, in its command line
DAEMON_DIR_ENV = "AVGEN_ROS2_DAEMON_DIR"  # where `ros2` puts (and looks for) the daemon's socket


def wait_until(condition: Callable[[], bool], timeout: float, pause: Callable[[], Any] | None = None) -> bool:
    """Whether ``condition()`` holds within ``timeout`` s; between two checks ``pause()`` (default:
    sleep 0.05 s)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        if pause is None:
            time.sleep(0.05)
        else:
            pause()
    return condition()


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
        return spin_until(self.executor, condition, timeout, step=step)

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


class SpunPeer:
    """Nodes of this test process on a Context of their own, spun by an executor on a background
    thread until ``close()``. A subclass creates its nodes on ``self.context`` and then calls
    ``spin(nodes...)``; ``destroy_entities()`` is where it destroys what must go before its nodes
    (action servers and clients)."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.stop = threading.Event()
        self.nodes: list[Node] = []
        self.threads: list[threading.Thread] = []

    def spin(self, *nodes: Node, executor: Executor | None = None, also: tuple[Callable[[], None], ...] = ()) -> None:
        """Spin ``nodes`` with ``executor`` (default: a SingleThreadedExecutor) on a thread of
        its own; ``also``: more functions to run on threads until ``stop`` is set."""
        self.nodes = list(nodes)
        self.executor = executor or SingleThreadedExecutor(context=self.context)
        for node in nodes:
            self.executor.add_node(node)
        self.threads = [threading.Thread(target=target, daemon=True) for target in (self._spin, *also)]
        for thread in self.threads:
            thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(self, condition: Callable[[], bool], timeout: float) -> bool:
        return wait_until(condition, timeout, lambda: self.stop.wait(0.02))

    def destroy_entities(self) -> None:
        """Called after the executor has stopped and before the nodes are destroyed."""

    def close(self) -> None:
        self.stop.set()
        for thread in self.threads:
            thread.join(5)
        self.executor.shutdown()
        self.destroy_entities()
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


def peer_fixture(make: Callable[[], SpunPeer], scope: str = "module") -> Any:
    """A fixture (assign it to the name the tests ask for) of ``make()``, closed afterwards."""

    @pytest.fixture(scope=scope)
    def peer() -> Iterator[SpunPeer]:
        p = make()
        yield p
        p.close()

    return peer


# -- the workspace's `ros2` command, run as a user runs it ---------------------------------------


def ros2(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROS2), *args], capture_output=True, text=True, timeout=timeout)


def ok(result: subprocess.CompletedProcess) -> str:
    """The stdout of a command that must have succeeded."""
    assert result.returncode == 0, f"{result.args}: {result.stdout}{result.stderr}"
    return result.stdout


# A command for ros2_all: its arguments, or (arguments, shows) for a listing run until it shows
# what the test waits for.
Command = list[str] | tuple[list[str], Callable[[str], bool]]


def _run(args: list[str], deadline: float) -> subprocess.CompletedProcess:
    """One command, ended at ``deadline``: by SIGABRT first, so that faulthandler prints where it
    hung into the stderr the failure shows (a kill alone left an empty one), then by SIGKILL."""
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}
    proc = subprocess.Popen([str(ROS2), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        out, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        try:
            out, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        err = f"{err}\n(still running at the deadline: stopped with SIGABRT)"
    return subprocess.CompletedProcess([str(ROS2), *args], proc.returncode, out, err)


def ros2_all(commands: list[Command], timeout: float = 60) -> list[subprocess.CompletedProcess]:
    """Run the commands concurrently; their results in order.

    A command given as ``(args, shows)`` is a whole-graph listing, whose ``--spin-time`` is a fixed
    wait: instead of a spin time long enough for the slowest discovery, it spins briefly and runs
    again, while it succeeds without ``shows(stdout)`` (what the test waits for has not been
    discovered yet), until ``timeout``; its last run is the result.
    """
    deadline = time.monotonic() + timeout
    results: list[Any] = [None] * len(commands)

    def run(i: int, command: Command) -> None:
        args, shows = command if isinstance(command, tuple) else (command, None)
        while True:
            results[i] = result = _run(args, deadline)
            if shows is None or result.returncode != 0 or shows(result.stdout) or time.monotonic() >= deadline:
                return

    threads = [threading.Thread(target=run, args=(i, c), daemon=True) for i, c in enumerate(commands)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return results


class Streaming:
    """A long-running command (hz, bw, send_goal -f) whose stdout lines are collected as they come."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([str(ROS2), *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self.cond = threading.Condition()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self.cond:
                self.lines.append(line.rstrip("\n"))
                self.cond.notify_all()

    def wait_for(self, condition: Callable[[list[str]], bool], timeout: float) -> list[str]:
        with self.cond:
            self.cond.wait_for(lambda: condition(self.lines) or self.proc.poll() is not None, timeout)
            return list(self.lines)

    def interrupt(self) -> int:
        """Ctrl-C (unless it has exited); its exit code (SIGKILL after 10 s)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()

    def output(self, timeout: float) -> str:
        """Everything it printed, once it has exited (SIGKILL after ``timeout`` s)."""
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.reader.join(5)  # it has the last lines once stdout is closed
        with self.cond:
            return "\n".join(self.lines) + "\n"


# -- the `ros2` daemon -----------------------------------------------------------------------------


def daemon_pids(run_dir: Path) -> list[int]:
    """Daemon processes serving a socket in ``run_dir``."""
    pids = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        with contextlib.suppress(OSError):  # a process that has gone meanwhile
            args = cmdline.read_bytes().split(b"\0")
            if DAEMON_SERVER.encode() in args and any(arg.startswith(str(run_dir).encode()) for arg in args):
                pids.append(int(cmdline.parent.name))
    return pids


@contextlib.contextmanager
def isolated_daemon() -> Iterator[Path]:
    """A runtime directory of its own for the daemons that ``ros2`` starts while the block runs
    (short: a Unix socket path has at most 107 bytes). On exit ``ros2 daemon stop``, and a check
    that no daemon process of the directory is left (one that is, is killed first)."""
    path = Path(tempfile.mkdtemp(prefix="avgen-daemon-"))
    before = os.environ.get(DAEMON_DIR_ENV)
    os.environ[DAEMON_DIR_ENV] = str(path)
    try:
        yield path
    finally:
        stop = ros2("daemon", "stop")
        gone = wait_until(lambda: not daemon_pids(path), 10)
        left = [] if gone else daemon_pids(path)
        for pid in left:  # not expected: stop the leftover so that it cannot outlive the suite
            os.kill(pid, signal.SIGKILL)
        if before is None:
            os.environ.pop(DAEMON_DIR_ENV)
        else:
            os.environ[DAEMON_DIR_ENV] = before
        shutil.rmtree(path, ignore_errors=True)
        assert stop.returncode == 0, stop.stdout + stop.stderr
        assert not left, f"daemon processes left after `ros2 daemon stop`: {left}"


def daemon_fixture(scope: str = "module", autouse: bool = True) -> Any:
    """A fixture (assign it to a name of the module) that gives the ``ros2`` daemons started
    meanwhile a runtime directory of their own (``isolated_daemon``, which it yields)."""

    @pytest.fixture(scope=scope, autouse=autouse)
    def daemon() -> Iterator[Path]:
        with isolated_daemon() as path:
            yield path

    return daemon
