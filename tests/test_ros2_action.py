"""The workspace's `ros2 action` verbs against a live action server, with ros2cli's formats.

The server (this test process, its own Context, a multi-threaded executor on a background
thread) serves the workspace's own avgen_msgs/action/FindSound on a name of its own (never the
navigator's /avgen/find_sound) with a fake episode: feedback for each step, a result made from the
goal (its episode id, ``reason`` "success"), a goal of split "reject" rejected, one of split
"abort" aborted, one of split "long" paced slowly so that the test can cancel it. An action
client node beside it is what `info` must list as the client. The commands run as separate
processes, as a user runs them; independent ones run concurrently. `action list` goes through
the daemon it starts (a runtime directory of this file's own, stopped at the end) and must print
what it prints with `--no-daemon`. Every wait is on a condition (a printed line, a process exit,
a server event) with a timeout; a listing with `--spin-time`, a fixed wait, spins briefly and
runs again until it shows the action.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

import pytest
import yaml
from geometry_msgs.msg import Point
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rosgraph import SpunPeer, Streaming, daemon_fixture, ok, peer_fixture, ros2_all

from avgen_msgs.action import FindSound

pytestmark = pytest.mark.dds

ACTION = "/test_find_sound"
TYPE = "avgen_msgs/action/FindSound"
SERVER = "avgen_action_server_peer"
CLIENT = "avgen_action_client_peer"
SPIN = "15"  # --spin-time for lookups: the most a command waits for its action (returns when found)
LIST_SPIN = "1"  # --spin-time for a listing without the daemon (a fixed wait, as ros2cli's): run again until complete
STEPS = 10  # the steps (feedback messages) of an episode, FAST_STEP s apart
FAST_STEP = 0.05
REJECT_SPLIT = "reject"
ABORT_SPLIT = "abort"
LONG_SPLIT = "long"  # a goal the test cancels: LONG_STEPS steps of STEP s
LONG_STEPS = 40
STEP = 0.25


def episode_id(goal: Any) -> str:
    return f"{goal.split}/{goal.index:04d}"


def feedback(goal: Any, steps: int) -> Any:
    """The fake episode's feedback after ``steps`` steps (exact in float32)."""
    waypoint = Point(x=float(steps), y=float(goal.index))
    return FindSound.Feedback(steps=steps, decisions=steps // 2, distance_travelled=0.25 * steps, waypoint=waypoint)


def result(goal: Any, steps: int, reason: str) -> Any:
    """The fake episode's result after ``steps`` steps, ended for ``reason``."""
    success = reason == "success"
    return FindSound.Result(
        success=success,
        spl=1.0 if success else 0.0,
        soft_spl=0.75 if success else 0.25,
        sna=0.5 if success else 0.0,
        distance_to_goal=0.0 if success else 2.5,
        actions=steps,
        collisions=steps // 4,
        episode_id=episode_id(goal),
        reason=reason,
    )


class Peer(SpunPeer):
    def __init__(self) -> None:
        super().__init__()
        self.server_node = Node(SERVER, context=self.context)
        self.client_node = Node(CLIENT, context=self.context)
        self.cancel_requested = threading.Event()
        self.lock = threading.Lock()
        self.finished: list[tuple[str, str]] = []  # (episode id, how the goal ended)
        self.server = ActionServer(
            self.server_node,
            FindSound,
            ACTION,
            self._execute,
            goal_callback=lambda goal: GoalResponse.REJECT if goal.split == REJECT_SPLIT else GoalResponse.ACCEPT,
            cancel_callback=self._cancel,
            callback_group=ReentrantCallbackGroup(),
        )
        self.client = ActionClient(self.client_node, FindSound, ACTION)
        self.spin(
            self.server_node, self.client_node, executor=MultiThreadedExecutor(num_threads=4, context=self.context)
        )

    def _cancel(self, goal_handle: Any) -> CancelResponse:
        self.cancel_requested.set()
        return CancelResponse.ACCEPT

    def _done(self, goal: Any, how: str, steps: int, reason: str) -> Any:
        with self.lock:
            self.finished.append((episode_id(goal), how))
        return result(goal, steps, reason)

    def _execute(self, goal_handle: Any) -> Any:
        goal = goal_handle.request
        slow = goal.split == LONG_SPLIT
        steps = LONG_STEPS if slow else STEPS
        for step in range(1, steps + 1):
            # Pacing of the server's work, not a wait of the test: feedback comes every STEP s.
            if self.stop.wait(STEP if slow else FAST_STEP) or goal_handle.is_cancel_requested:
                goal_handle.canceled()
                return self._done(goal, "canceled", step - 1, "canceled")
            goal_handle.publish_feedback(feedback(goal, step))
        if goal.split == ABORT_SPLIT:
            goal_handle.abort()
            return self._done(goal, "aborted", steps, "max_steps")
        goal_handle.succeed()
        return self._done(goal, "succeeded", steps, "success")

    def ended(self, episode: str) -> str | None:
        with self.lock:
            return next((how for e, how in self.finished if e == episode), None)

    def destroy_entities(self) -> None:
        self.server.destroy()
        self.client.destroy()


peer = peer_fixture(Peer)
# `action list` starts the `ros2` daemon: in a runtime directory of this file's own, stopped (and
# checked gone) when the file's tests are done.
daemon = daemon_fixture()


def block(text: str, title: str, end: str) -> Any:
    """The YAML printed after ``title`` (ros2cli indents only its first line) up to ``end``."""
    start = text.index(f"\n{title}:\n") + len(title) + 3
    return yaml.safe_load(text[start : text.index(end, start)].lstrip())


def goal_yaml(split: str, index: int = 0, seed: int = 0, timeout: float = 0.0) -> str:
    """A FindSound goal as send_goal prints it (message_to_yaml: every field, in order)."""
    return f"mode: 0\nsplit: {split}\nindex: {index}\nseed: {seed}\nmap_yaml: ''\nsound: ''\ntimeout: {timeout}\n"


def test_get_action_from_a_type_name():
    from avgen_ros2cli.api.action import get_action

    assert get_action(TYPE) is FindSound
    assert get_action("avgen_msgs/FindSound") is FindSound
    for name, error in (
        ("avgen_msgs/msg/FindSound", ValueError),
        ("FindSound", ValueError),
        ("no_such_pkg/action/FindSound", ModuleNotFoundError),
        ("avgen_msgs/action/NoSuchAction", AttributeError),
    ):
        with pytest.raises(error):
            get_action(name)


def test_list_info_and_type(peer: Peer):
    def shown(out: str) -> bool:
        return f"{ACTION} [{TYPE}]" in out.splitlines()

    listings = [["action", "list"], ["action", "list", "-t"], ["action", "list", "-c"]]
    results = ros2_all(
        [
            *listings,  # through the daemon (the first of them starts it)
            *[[*c, "--no-daemon"] for c in listings],  # a node of their own, until the graph has settled
            (["action", "list", "-t", "--no-daemon", "--spin-time", LIST_SPIN], shown),  # exactly LIST_SPIN s
            ["action", "info", "--spin-time", SPIN, ACTION],
            ["action", "info", "-t", "--spin-time", SPIN, ACTION],
            ["action", "type", "--spin-time", SPIN, ACTION],
            ["action", "info", "--spin-time", "1", "/test_no_such_action"],
        ]
    )
    through, direct = results[: len(listings)], results[len(listings) : 2 * len(listings)]
    fixed, info, typed, kind, unknown = results[2 * len(listings) :]
    # Through the daemon, a listing prints what it prints with --no-daemon.
    for d, n in zip(through, direct, strict=True):
        assert ok(d) == ok(n) and d.stderr == "", (
            f"{d.args}: through the daemon\n{d.stdout}{d.stderr}\nwithout\n{n.stdout}"
        )
    names, listing, count = through
    # Membership, not equality: another test process that drew the same ROS_DOMAIN_ID may add actions.
    assert ACTION in ok(names).splitlines()
    assert f"{ACTION} [{TYPE}]" in ok(listing).splitlines() and shown(ok(fixed))
    assert int(ok(count)) == len(ok(names).splitlines())
    assert ok(info) == f"Action: {ACTION}\nAction clients: 1\n    /{CLIENT}\nAction servers: 1\n    /{SERVER}\n"
    assert ok(typed) == (
        f"Action: {ACTION}\nAction clients: 1\n    /{CLIENT} [{TYPE}]\nAction servers: 1\n    /{SERVER} [{TYPE}]\n"
    )
    assert ok(kind) == f"{TYPE}\n"
    assert ok(unknown) == "Action: /test_no_such_action\nAction clients: 0\nAction servers: 0\n"


def test_send_goal_checks_its_arguments_first(capsys: pytest.CaptureFixture[str]):
    from avgen_ros2cli.cli import main

    # Both fail before any node is created, so they run in this process.
    no_such_type = "avgen_msgs/action/NoSuchAction"
    assert main(["action", "send_goal", ACTION, no_such_type]) == "The passed action type is invalid"
    assert main(["action", "send_goal", ACTION, TYPE, "{splits: test_unheard}"]) == (
        "Failed to populate message fields: 'FindSound_Goal' object has no attribute 'splits'"
    )
    assert (
        main(["action", "send_goal", ACTION, TYPE, "[3]"]) == "The passed value needs to be a dictionary in YAML format"
    )
    assert capsys.readouterr().out == ""


def test_send_goal_prints_feedback_and_result(peer: Peer):
    feedback, aborted, rejected, no_server = ros2_all(
        [
            ["action", "send_goal", "--feedback", ACTION, TYPE, "{split: test_unheard, index: 7, timeout: 30}"],
            ["action", "send_goal", ACTION, TYPE, f"split: {ABORT_SPLIT}"],
            ["action", "send_goal", ACTION, TYPE, f"{{split: {REJECT_SPLIT}, index: 3}}"],
            ["action", "send_goal", "--server-timeout", "1", "/test_no_server", TYPE],
        ]
    )
    text = ok(feedback)
    sent = goal_yaml("test_unheard", index=7, timeout=30.0)  # the integer 30 written into the float64
    head = f"Waiting for an action server to become available...\nSending goal:\n     {sent}\n"
    assert text.startswith(head), text  # ros2cli indents only the first line of the YAML
    accepted = [line for line in text.splitlines() if line.startswith("Goal accepted with ID: ")]
    assert len(accepted) == 1 and f"\n{accepted[0]}\n\n" in text, text
    goal_id = accepted[0].removeprefix("Goal accepted with ID: ")
    assert len(goal_id) == 32 and int(goal_id, 16) >= 0, text
    # The rest: Feedback blocks, the Result, the status. The server's first feedback may reach the
    # command before its answer to the goal (ros2cli's send_goal has the same race), so the
    # accepted line can come after feedback; feedback published before the command's subscription
    # matched may be lost: at least one, each the server's feedback for its step, in order.
    *shown, result_block, status = text[len(head) :].replace(f"{accepted[0]}\n\n", "", 1).split("\n\n")
    assert shown and all(b.startswith("Feedback:\n    ") for b in shown), text
    feedback_msgs = [yaml.safe_load(b.removeprefix("Feedback:\n").lstrip()) for b in shown]
    steps = [f["steps"] for f in feedback_msgs]
    assert steps == sorted(set(steps)) and set(steps) <= set(range(1, STEPS + 1)), text
    for s, f in zip(steps, feedback_msgs, strict=True):
        assert f == {
            "steps": s,
            "decisions": s // 2,
            "distance_travelled": 0.25 * s,
            "waypoint": {"x": float(s), "y": 7.0, "z": 0.0},
        }, text
    assert result_block.startswith("Result:\n    "), text
    assert yaml.safe_load(result_block.removeprefix("Result:\n").lstrip()) == {
        "success": True,
        "spl": 1.0,
        "soft_spl": 0.75,
        "sna": 0.5,
        "distance_to_goal": 0.0,
        "actions": STEPS,
        "collisions": STEPS // 4,
        "episode_id": "test_unheard/0007",
        "reason": "success",
    }, text
    assert status == "Goal finished with status: SUCCEEDED\n", text

    text = ok(aborted)
    assert "Feedback:" not in text, text
    assert block(text, "Result", "\n\nGoal finished") == {
        "success": False,
        "spl": 0.0,
        "soft_spl": 0.25,
        "sna": 0.0,
        "distance_to_goal": 2.5,
        "actions": STEPS,
        "collisions": STEPS // 4,
        "episode_id": f"{ABORT_SPLIT}/0000",
        "reason": "max_steps",
    }, text
    assert text.endswith("\nGoal finished with status: ABORTED\n")
    assert ok(rejected).endswith(f"\n     {goal_yaml(REJECT_SPLIT, index=3)}\nGoal was rejected.\n")
    assert no_server.returncode == 1 and no_server.stdout == "Waiting for an action server to become available...\n"
    assert no_server.stderr == "Timed out after 1 s waiting for an action server for '/test_no_server'\n"
    assert peer.wait_for(
        lambda: peer.ended("test_unheard/0007") == "succeeded" and peer.ended(f"{ABORT_SPLIT}/0000") == "aborted", 10
    ), peer.finished
    assert peer.ended(f"{REJECT_SPLIT}/0003") is None  # never executed


def test_sigint_cancels_the_running_goal(peer: Peer):
    goal = Streaming("action", "send_goal", "-f", ACTION, TYPE, f"{{split: {LONG_SPLIT}}}")
    lines = goal.wait_for(lambda ls: ls.count("Feedback:") >= 2, 45)
    assert lines.count("Feedback:") >= 2, lines
    goal.proc.send_signal(signal.SIGINT)  # Ctrl-C
    text = goal.output(30)
    assert goal.proc.returncode == signal.SIGINT, text  # 2, as ros2cli after a Ctrl-C
    assert text.endswith("\nCanceling goal...\nGoal canceled.\n"), text
    assert "Result:" not in text
    assert peer.cancel_requested.is_set()
    assert peer.wait_for(lambda: peer.ended(f"{LONG_SPLIT}/0000") == "canceled", 10), peer.finished
