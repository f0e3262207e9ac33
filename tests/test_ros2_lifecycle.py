"""The workspace's `ros2 lifecycle` verbs against a live lifecycle node, with ros2cli's formats.

A tiny rclpy LifecycleNode of this test process (its own Context, executor on a background
thread) is driven through configure / activate / deactivate / cleanup by `ros2 lifecycle set`,
and refuses a configure on request; a plain node beside it must not count as a lifecycle node.
The commands run as separate processes, as a user runs them; independent ones run concurrently.
Every wait is on a condition with a timeout (the commands' own discovery waits included; a
listing, whose spin time is a fixed wait, spins briefly and runs again until it shows the node).
"""

from __future__ import annotations

import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node

pytestmark = pytest.mark.dds

ROOT = Path(__file__).resolve().parents[1]
ROS2 = str(ROOT / "tools" / "bin" / "ros2")
PEER = "avgen_lc_peer"
PLAIN = "avgen_plain_peer"
SPIN = "15"  # --spin-time for lookups: the most a command waits for its node (returns when found)
LIST_SPIN = "1"  # --spin-time for whole-graph listings (a fixed wait, as ros2cli's): run again until complete

UNCONFIGURED_TRANSITIONS = (
    "- configure [1]\n\tStart: unconfigured\n\tGoal: configuring\n"
    "- shutdown [5]\n\tStart: unconfigured\n\tGoal: shuttingdown\n"
)
ACTIVE_TRANSITIONS = (
    "- deactivate [4]\n\tStart: active\n\tGoal: deactivating\n- shutdown [7]\n\tStart: active\n\tGoal: shuttingdown\n"
)


class _Managed(LifecycleNode):
    """Records each transition callback; refuses configure while ``refuse`` is set."""

    def __init__(self, context: rclpy.Context) -> None:
        super().__init__(PEER, context=context)
        self.refuse = threading.Event()
        self.calls: list[str] = []

    def _record(self, name: str) -> TransitionCallbackReturn:
        self.calls.append(name)
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.refuse.is_set():
            self.calls.append("configure refused")
            return TransitionCallbackReturn.FAILURE
        return self._record("configure")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._record("activate")

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._record("deactivate")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._record("cleanup")


class Peer:
    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.managed = _Managed(self.context)
        self.plain = Node(PLAIN, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.managed)
        self.executor.add_node(self.plain)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.executor.shutdown()
        self.managed.destroy_node()
        self.plain.destroy_node()
        self.context.try_shutdown()


@pytest.fixture(scope="module")
def peer():
    p = Peer()
    yield p
    p.close()


def ros2(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([ROS2, *args], capture_output=True, text=True, timeout=timeout)


Command = list[str] | tuple[list[str], Callable[[str], bool]]


def _run(args: list[str], deadline: float) -> subprocess.CompletedProcess:
    proc = subprocess.Popen([ROS2, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return subprocess.CompletedProcess([ROS2, *args], proc.returncode, out, err)


def ros2_all(commands: list[Command], timeout: float = 60) -> list[subprocess.CompletedProcess]:
    """Run the commands concurrently; their results in order.

    A command given as ``(args, shows)`` is a whole-graph listing, whose ``--spin-time`` is a fixed
    wait: instead of a spin time long enough for the slowest discovery, it spins LIST_SPIN and runs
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


def ok(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 0, f"{result.args}: {result.stdout}{result.stderr}"
    return result.stdout


def test_find_transition_by_label_or_id():
    from lifecycle_msgs.msg import Transition, TransitionDescription

    from avgen_ros2cli.api.lifecycle import find_transition

    available = [
        TransitionDescription(transition=Transition(id=1, label="configure")),
        TransitionDescription(transition=Transition(id=5, label="shutdown")),
    ]
    assert find_transition(available, "configure").id == 1
    assert find_transition(available, "5").label == "shutdown"
    with pytest.raises(RuntimeError) as error:
        find_transition(available, "activate")
    assert str(error.value) == "Unknown transition requested, available ones are:\n- configure [1]\n- shutdown [5]"


def test_nodes_get_and_list_in_the_unconfigured_state(peer: Peer):
    nodes, count, get, listing, every, not_lifecycle, unknown, unavailable = ros2_all(
        [
            (["lifecycle", "nodes", "--spin-time", LIST_SPIN], lambda out: f"/{PEER}" in out.splitlines()),
            (["lifecycle", "nodes", "-c", "--spin-time", LIST_SPIN], lambda out: out.strip() not in ("", "0")),
            ["lifecycle", "get", "--spin-time", SPIN, f"/{PEER}"],
            ["lifecycle", "list", "--spin-time", SPIN, PEER],  # relative name: made absolute
            ["lifecycle", "list", "--spin-time", SPIN, f"/{PEER}", "--all"],
            ["lifecycle", "get", "--spin-time", "2", f"/{PLAIN}"],
            ["lifecycle", "set", "--spin-time", "2", "/no_such_node", "configure"],
            ["lifecycle", "set", "--spin-time", SPIN, f"/{PEER}", "activate"],
        ]
    )
    # Exactly these on this test's own domain; membership only, so that another test process that
    # drew the same ROS_DOMAIN_ID cannot fail it.
    listed = ok(nodes).splitlines()
    assert f"/{PEER}" in listed and f"/{PLAIN}" not in listed, listed  # the plain node has no lifecycle services
    assert listed == sorted(listed) and int(ok(count)) >= 1
    assert ok(get) == "unconfigured [1]\n"
    assert ok(listing) == UNCONFIGURED_TRANSITIONS
    text = ok(every)
    assert text.count("\n- ") + 1 == 25 and "- transition_success [30]\n\tStart: activating\n\tGoal: active\n" in text
    for result in (not_lifecycle, unknown):
        assert result.returncode == 1 and result.stderr == "Node not found\n", result.stdout + result.stderr
    assert unavailable.returncode == 1
    assert unavailable.stderr == "Unknown transition requested, available ones are:\n- configure [1]\n- shutdown [5]\n"
    assert peer.managed.calls == []


def test_set_drives_the_node_through_its_lifecycle_and_a_refused_transition_fails(peer: Peer):
    node = f"/{PEER}"
    assert ok(ros2("lifecycle", "set", "--spin-time", SPIN, node, "configure")) == "Transitioning successful\n"
    assert ok(ros2("lifecycle", "set", "--spin-time", SPIN, node, "3")) == "Transitioning successful\n"  # by id
    every, listing = ros2_all(
        [
            (["lifecycle", "get", "--spin-time", LIST_SPIN], lambda out: f"{node}: active [3]" in out.splitlines()),
            ["lifecycle", "list", "--spin-time", SPIN, node],
        ]
    )
    assert f"{node}: active [3]" in ok(every).splitlines()  # without a node: every lifecycle node, named
    assert ok(listing) == ACTIVE_TRANSITIONS
    assert ok(ros2("lifecycle", "set", "--spin-time", SPIN, node, "deactivate")) == "Transitioning successful\n"
    assert ok(ros2("lifecycle", "set", "--spin-time", SPIN, node, "cleanup")) == "Transitioning successful\n"
    assert peer.managed.calls == ["configure", "activate", "deactivate", "cleanup"]

    peer.managed.refuse.set()
    try:
        refused = ros2("lifecycle", "set", "--spin-time", SPIN, node, "configure")
    finally:
        peer.managed.refuse.clear()
    # ros2cli's words on stderr; exit 1 (ros2cli exits 0), as a failed `ros2 param set` here
    assert refused.returncode == 1 and refused.stdout == "", refused.stdout + refused.stderr
    assert refused.stderr == "Transitioning failed\n"
    assert peer.managed.calls[-1] == "configure refused"
    assert ok(ros2("lifecycle", "get", "--spin-time", SPIN, node)) == "unconfigured [1]\n"  # back where it was
