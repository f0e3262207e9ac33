"""The workspace's `ros2 action` verbs against a live action server, with ros2cli's formats.

No action type of the workspace exists yet, so the server uses test_msgs/action/Fibonacci (the
ros-jazzy-test-msgs wheel; the file is skipped without it). The server (this test process, its
own Context, a multi-threaded executor on a background thread) publishes feedback for each
number, rejects negative orders, aborts order 13, and stops a goal that is cancelled; an action
client node beside it is what `info` must list as the client. The commands run as separate
processes, as a user runs them; independent ones run concurrently. Every wait is on a condition
(a printed line, a process exit, a server event) with a timeout.
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

Fibonacci = pytest.importorskip("test_msgs.action", reason="needs the ros-jazzy-test-msgs wheel").Fibonacci

pytestmark = pytest.mark.dds

ROOT = Path(__file__).resolve().parents[1]
ROS2 = str(ROOT / "tools" / "bin" / "ros2")
ACTION = "/avgen_test/fibonacci"
TYPE = "test_msgs/action/Fibonacci"
SERVER = "avgen_action_server_peer"
CLIENT = "avgen_action_client_peer"
SPIN = "15"  # --spin-time for lookups: the most a command waits for its action (returns when found)
LIST_SPIN = "5"  # --spin-time for whole-graph listings (a fixed wait, as ros2cli's)
ABORT_ORDER = 13
LONG_ORDER = 40  # a goal the test cancels: 40 feedback steps of STEP s
STEP = 0.25


class Peer:
    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.server_node = Node(SERVER, context=self.context)
        self.client_node = Node(CLIENT, context=self.context)
        self.stop = threading.Event()
        self.cancel_requested = threading.Event()
        self.lock = threading.Lock()
        self.finished: list[tuple[int, str]] = []  # (order, how the goal ended)
        self.server = ActionServer(
            self.server_node,
            Fibonacci,
            ACTION,
            self._execute,
            goal_callback=lambda goal: GoalResponse.REJECT if goal.order < 0 else GoalResponse.ACCEPT,
            cancel_callback=self._cancel,
            callback_group=ReentrantCallbackGroup(),
        )
        self.client = ActionClient(self.client_node, Fibonacci, ACTION)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.executor.add_node(self.server_node)
        self.executor.add_node(self.client_node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _cancel(self, goal_handle: Any) -> CancelResponse:
        self.cancel_requested.set()
        return CancelResponse.ACCEPT

    def _done(self, order: int, how: str, sequence: list[int]) -> Any:
        with self.lock:
            self.finished.append((order, how))
        return Fibonacci.Result(sequence=sequence)

    def _execute(self, goal_handle: Any) -> Any:
        order = goal_handle.request.order
        sequence = [0, 1]
        for i in range(1, order):
            # Pacing of the server's work, not a wait of the test: feedback comes every STEP s.
            if self.stop.wait(STEP if order == LONG_ORDER else 0.05) or goal_handle.is_cancel_requested:
                goal_handle.canceled()
                return self._done(order, "canceled", sequence)
            sequence.append(sequence[i] + sequence[i - 1])
            goal_handle.publish_feedback(Fibonacci.Feedback(sequence=sequence))
        if order == ABORT_ORDER:
            goal_handle.abort()
            return self._done(order, "aborted", sequence)
        goal_handle.succeed()
        return self._done(order, "succeeded", sequence)

    def wait_for(self, condition: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.stop.wait(0.02)
        return condition()

    def ended(self, order: int) -> str | None:
        with self.lock:
            return next((how for o, how in self.finished if o == order), None)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.executor.shutdown()
        self.server.destroy()
        self.client.destroy()
        self.server_node.destroy_node()
        self.client_node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture(scope="module")
def peer():
    p = Peer()
    yield p
    p.close()


def ros2_all(commands: list[list[str]], timeout: float = 60) -> list[subprocess.CompletedProcess]:
    """Run the commands concurrently; their results in order."""
    procs = [subprocess.Popen([ROS2, *c], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
    deadline = time.monotonic() + timeout
    results = []
    for cmd, proc in zip(commands, procs, strict=True):
        try:
            out, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        results.append(subprocess.CompletedProcess([ROS2, *cmd], proc.returncode, out, err))
    return results


def ok(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 0, f"{result.args}: {result.stdout}{result.stderr}"
    return result.stdout


def block(text: str, title: str, end: str) -> Any:
    """The YAML printed after ``title`` (ros2cli indents only its first line) up to ``end``."""
    start = text.index(f"\n{title}:\n") + len(title) + 3
    return yaml.safe_load(text[start : text.index(end, start)].lstrip())


def fibonacci(order: int) -> list[int]:
    sequence = [0, 1]
    for i in range(1, order):
        sequence.append(sequence[i] + sequence[i - 1])
    return sequence


class Streaming:
    """A long-running command whose stdout lines are collected as they come."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([ROS2, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self.cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self.cond:
                self.lines.append(line.rstrip("\n"))
                self.cond.notify_all()

    def wait_for(self, condition: Callable[[list[str]], bool], timeout: float) -> list[str]:
        with self.cond:
            self.cond.wait_for(lambda: condition(self.lines) or self.proc.poll() is not None, timeout)
            return list(self.lines)

    def output(self, timeout: float) -> str:
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.wait_for(lambda ls: False, 2)  # the reader has the last lines once stdout closed
        return "\n".join(self.lines) + "\n"


def test_get_action_from_a_type_name():
    from avgen_ros2cli.api.action import get_action

    assert get_action(TYPE) is Fibonacci
    assert get_action("test_msgs/Fibonacci") is Fibonacci
    for name, error in (
        ("test_msgs/msg/Fibonacci", ValueError),
        ("Fibonacci", ValueError),
        ("no_such_pkg/action/Fibonacci", ModuleNotFoundError),
        ("test_msgs/action/NoSuchAction", AttributeError),
    ):
        with pytest.raises(error):
            get_action(name)


def test_list_info_and_type(peer: Peer):
    listing, count, info, typed, kind, unknown = ros2_all(
        [
            ["action", "list", "-t", "--spin-time", LIST_SPIN],
            ["action", "list", "-c", "--spin-time", LIST_SPIN],
            ["action", "info", "--spin-time", SPIN, ACTION],
            ["action", "info", "-t", "--spin-time", SPIN, ACTION],
            ["action", "type", "--spin-time", SPIN, ACTION],
            ["action", "info", "--spin-time", "1", "/avgen_test/no_such_action"],
        ]
    )
    # Membership, not equality: another test process that drew the same ROS_DOMAIN_ID may add actions.
    assert f"{ACTION} [{TYPE}]" in ok(listing).splitlines()
    assert int(ok(count)) >= 1
    assert ok(info) == f"Action: {ACTION}\nAction clients: 1\n    /{CLIENT}\nAction servers: 1\n    /{SERVER}\n"
    assert ok(typed) == (
        f"Action: {ACTION}\nAction clients: 1\n    /{CLIENT} [{TYPE}]\nAction servers: 1\n    /{SERVER} [{TYPE}]\n"
    )
    assert ok(kind) == f"{TYPE}\n"
    assert ok(unknown) == "Action: /avgen_test/no_such_action\nAction clients: 0\nAction servers: 0\n"


def test_send_goal_checks_its_arguments_first(capsys: pytest.CaptureFixture[str]):
    from avgen_ros2cli.cli import main

    # Both fail before any node is created, so they run in this process.
    assert main(["action", "send_goal", ACTION, "test_msgs/action/NoSuchAction"]) == "The passed action type is invalid"
    assert main(["action", "send_goal", ACTION, TYPE, "{orders: 3}"]) == (
        "Failed to populate message fields: 'Fibonacci_Goal' object has no attribute 'orders'"
    )
    assert (
        main(["action", "send_goal", ACTION, TYPE, "[3]"]) == "The passed value needs to be a dictionary in YAML format"
    )
    assert capsys.readouterr().out == ""


def test_send_goal_prints_feedback_and_result(peer: Peer):
    feedback, aborted, rejected, no_server = ros2_all(
        [
            ["action", "send_goal", "--feedback", ACTION, TYPE, "{order: 6}"],
            ["action", "send_goal", ACTION, TYPE, f"order: {ABORT_ORDER}"],
            ["action", "send_goal", ACTION, TYPE, "{order: -1}"],
            ["action", "send_goal", "--server-timeout", "1", "/avgen_test/no_server", TYPE],
        ]
    )
    text = ok(feedback)
    assert text.startswith("Waiting for an action server to become available...\nSending goal:\n     order: 6\n\n")
    lines = text.splitlines()
    accepted = lines[4]
    assert accepted.startswith("Goal accepted with ID: ") and len(accepted.split(": ")[1]) == 32, text
    int(accepted.split(": ")[1], 16)
    assert lines[5] == ""
    # Feedback published before the command's subscription matched may be lost: at least one, each a
    # prefix of the sequence, in order.
    shown = [yaml.safe_load(part.split("\n\n")[0].lstrip())["sequence"] for part in text.split("\nFeedback:\n")[1:]]
    assert shown and all(s == fibonacci(6)[: len(s)] for s in shown), text
    assert [len(s) for s in shown] == sorted(len(s) for s in shown)
    assert block(text, "Result", "\n\nGoal finished") == {"sequence": fibonacci(6)}
    assert text.endswith("\n\nGoal finished with status: SUCCEEDED\n")

    text = ok(aborted)
    assert "Feedback:" not in text and block(text, "Result", "\n\nGoal finished") == {"sequence": fibonacci(13)}
    assert text.endswith("\nGoal finished with status: ABORTED\n")
    assert ok(rejected).endswith("\n     order: -1\n\nGoal was rejected.\n")
    assert no_server.returncode == 1 and no_server.stdout == "Waiting for an action server to become available...\n"
    assert no_server.stderr == "Timed out after 1 s waiting for an action server for '/avgen_test/no_server'\n"
    assert peer.wait_for(lambda: peer.ended(6) == "succeeded" and peer.ended(ABORT_ORDER) == "aborted", 10)


def test_sigint_cancels_the_running_goal(peer: Peer):
    goal = Streaming("action", "send_goal", "-f", ACTION, TYPE, f"{{order: {LONG_ORDER}}}")
    lines = goal.wait_for(lambda ls: ls.count("Feedback:") >= 2, 45)
    assert lines.count("Feedback:") >= 2, lines
    goal.proc.send_signal(signal.SIGINT)  # Ctrl-C
    text = goal.output(30)
    assert goal.proc.returncode == signal.SIGINT, text  # 2, as ros2cli after a Ctrl-C
    assert text.endswith("\nCanceling goal...\nGoal canceled.\n"), text
    assert "Result:" not in text
    assert peer.cancel_requested.is_set()
    assert peer.wait_for(lambda: peer.ended(LONG_ORDER) == "canceled", 10), peer.finished
