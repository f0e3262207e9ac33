"""The workspace's `ros2 lifecycle` verbs against a live lifecycle node, with ros2cli's formats.

A tiny rclpy LifecycleNode of this test process (its own Context, executor on a background
thread) is driven through configure / activate / deactivate / cleanup by `ros2 lifecycle set`,
and refuses a configure on request; a plain node beside it must not count as a lifecycle node.
The commands run as separate processes, as a user runs them; independent ones run concurrently.
The listings (`nodes`, `get` without a node) go through the daemon they start (a runtime
directory of this file's own, stopped at the end) and must print what they print with
`--no-daemon`. Every wait is on a condition with a timeout (the commands' own discovery waits
included; a listing with `--spin-time`, a fixed wait, spins briefly and runs again until it shows
the node).
"""

from __future__ import annotations

import threading

import pytest
import rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rosgraph import SpunPeer, daemon_fixture, ok, peer_fixture, ros2, ros2_all

pytestmark = pytest.mark.dds

PEER = "avgen_lc_peer"
PLAIN = "avgen_plain_peer"
SPIN = "15"  # --spin-time for lookups: the most a command waits for its node (returns when found)
LIST_SPIN = "1"  # --spin-time for a listing without the daemon (a fixed wait, as ros2cli's): run again until complete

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

    def destroy_node(self) -> None:
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()  # else the node stays in the graph (avgen_ros.lifecycle)


class Peer(SpunPeer):
    def __init__(self) -> None:
        super().__init__()
        self.managed = _Managed(self.context)
        self.plain = Node(PLAIN, context=self.context)
        self.spin(self.managed, self.plain)


peer = peer_fixture(Peer)
# The listings start the `ros2` daemon: in a runtime directory of this file's own, stopped (and
# checked gone) when the file's tests are done.
daemon = daemon_fixture()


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
    def shown(out: str) -> bool:
        return f"/{PEER}" in out.splitlines()

    listings = [["lifecycle", "nodes"], ["lifecycle", "nodes", "-c"], ["lifecycle", "get"]]  # get: every node
    results = ros2_all(
        [
            *listings,  # through the daemon (the first of them starts it)
            *[[*c, "--no-daemon"] for c in listings],  # a node of their own, until the graph has settled
            (["lifecycle", "nodes", "--no-daemon", "--spin-time", LIST_SPIN], shown),  # exactly LIST_SPIN s
            ["lifecycle", "get", "--spin-time", SPIN, f"/{PEER}"],
            ["lifecycle", "list", "--spin-time", SPIN, PEER],  # relative name: made absolute
            ["lifecycle", "list", "--spin-time", SPIN, f"/{PEER}", "--all"],
            ["lifecycle", "get", "--spin-time", "2", f"/{PLAIN}"],
            ["lifecycle", "set", "--spin-time", "2", "/no_such_node", "configure"],
            ["lifecycle", "set", "--spin-time", SPIN, f"/{PEER}", "activate"],
        ]
    )
    through, direct = results[: len(listings)], results[len(listings) : 2 * len(listings)]
    fixed, get, listing, every, not_lifecycle, unknown, unavailable = results[2 * len(listings) :]
    # Through the daemon, a listing prints what it prints with --no-daemon.
    for d, n in zip(through, direct, strict=True):
        assert ok(d) == ok(n) and d.stderr == "", (
            f"{d.args}: through the daemon\n{d.stdout}{d.stderr}\nwithout\n{n.stdout}"
        )
    nodes, count, every_state = through
    # Exactly these on this test's own domain; membership only, so that another test process that
    # drew the same ROS_DOMAIN_ID cannot fail it.
    listed = ok(nodes).splitlines()
    assert f"/{PEER}" in listed and f"/{PLAIN}" not in listed, listed  # the plain node has no lifecycle services
    assert listed == sorted(listed) and int(ok(count)) == len(listed)
    assert f"/{PEER}: unconfigured [1]" in ok(every_state).splitlines()
    assert f"/{PEER}" in ok(fixed).splitlines()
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

    def active(out: str) -> bool:
        return f"{node}: active [3]" in out.splitlines()

    every, direct, fixed, listing = ros2_all(
        [
            ["lifecycle", "get"],  # through the daemon, which the first test started
            ["lifecycle", "get", "--no-daemon"],
            (["lifecycle", "get", "--no-daemon", "--spin-time", LIST_SPIN], active),
            ["lifecycle", "list", "--spin-time", SPIN, node],
        ]
    )
    assert f"{node}: active [3]" in ok(every).splitlines()  # without a node: every lifecycle node, named
    assert ok(every) == ok(direct) and every.stderr == "", (
        f"through the daemon\n{every.stdout}\nwithout\n{direct.stdout}"
    )
    assert f"{node}: active [3]" in ok(fixed).splitlines()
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
