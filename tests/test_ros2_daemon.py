"""`ros2 daemon start | stop | status`, and the list and info verbs through the daemon.

- the daemon's output lines are ros2cli's, and it is gone after `stop`;
- a verb through the daemon prints what the same verb prints with `--no-daemon`; a daemon that
  cannot be started is one line on stderr, and the verb discovers the graph itself;
- the key one: against the real five-node graph, with every core busy, the very first
  `ros2 topic list` (which starts the daemon) and `ros2 node list` list every topic and node.

This process's ROS_DOMAIN_ID is its own (conftest.py); each test gives the daemon a runtime
directory of its own and stops it in the fixture's finaliser, which also checks that no daemon
process of that directory is left. Every wait is on a condition with a timeout.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.node import Node
from rosgraph import (
    ROS2,
    NodeProcess,
    Probe,
    SpunPeer,
    daemon_fixture,
    daemon_pids,
    peer_fixture,
    ros2,
    ros2_all,
    wait_until,
)
from std_msgs.msg import Int64, String

pytestmark = pytest.mark.dds

PEER = "daemon_test_peer"
STACK = [  # the five nodes as `stack` starts them: `ros2 run` with the avgen_bringup parameter files
    ("avgen_sim", "sim_node", "-p", "start_episode:=test_unheard/3"),  # drives an episode on its own
    ("avgen_perception", "occupancy_node"),
    ("avgen_perception", "acoustic_node"),
    ("avgen_planner", "planner_node"),
    ("avgen_policy", "policy_node"),
]


def daemon_log(run_dir: Path) -> str:
    """What the daemons of ``run_dir`` wrote (when they started, when their graph settled)."""
    return "".join(f"--- {p.name}\n{p.read_text()}" for p in sorted(run_dir.glob("*.log")))


# The daemon's runtime directory for each test that asks for it; the finaliser stops the daemon
# and checks that no daemon process is left (``rosgraph.isolated_daemon``).
run_dir = daemon_fixture(scope="function", autouse=False)


class Peer(SpunPeer):
    """A node of this test process (own Context, executor on a thread): a publisher, a
    subscription and its parameter services."""

    def __init__(self) -> None:
        super().__init__()
        self.node = Node(PEER, context=self.context)
        self.node.declare_parameter("gain", 1)
        self.node.create_publisher(String, "/daemon_test/chatter", 10)
        self.node.create_subscription(Int64, "/daemon_test/count", lambda m: None, 10)
        self.spin(self.node)


peer = peer_fixture(Peer, scope="function")


def test_daemon_start_status_stop(run_dir: Path):
    assert ros2("daemon", "status").stdout == "The daemon is not running\n"
    assert ros2("daemon", "stop").stdout == "The daemon is not running\n"
    started = ros2("daemon", "start")
    assert started.returncode == 0 and started.stdout == "The daemon has been started\n", started.stderr
    assert ros2("daemon", "status").stdout == "The daemon is running\n"
    assert ros2("daemon", "start").stdout == "The daemon is already running\n"
    (pid,) = daemon_pids(run_dir)
    stopped = ros2("daemon", "stop")
    assert stopped.returncode == 0 and stopped.stdout == "The daemon has been stopped\n", stopped.stderr
    assert wait_until(lambda: not Path(f"/proc/{pid}").exists(), 10), "the daemon process is still there"
    assert ros2("daemon", "status").stdout == "The daemon is not running\n"


def test_verbs_through_the_daemon_print_what_they_print_without_it(run_dir: Path, peer: Peer):
    verbs = [
        ["topic", "list", "-t"],
        ["topic", "info", "-v", "/daemon_test/chatter"],
        ["node", "list"],
        ["node", "info", f"/{PEER}"],
        ["service", "list", "-t"],
        ["param", "list"],
    ]
    unavailable = {**os.environ, "AVGEN_ROS2_DAEMON_DIR": "/dev/null/avgen"}  # cannot be created
    fallback = subprocess.Popen(
        [str(ROS2), "node", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=unavailable
    )
    # All at once: one of the first verbs starts the daemon, the others wait for its first answer.
    results = ros2_all(verbs + [[*v, "--no-daemon"] for v in verbs], timeout=90)
    through, direct = results[: len(verbs)], results[len(verbs) :]
    fallback_out, fallback_err = fallback.communicate(timeout=60)
    assert ros2("daemon", "status").stdout == "The daemon is running\n"
    for verb, d, n in zip(verbs, through, direct, strict=True):
        assert d.returncode == 0 and n.returncode == 0, f"{verb}: {d.stderr} / {n.stderr}"
        assert d.stderr == "", f"{verb}: {d.stderr}"
        assert d.stdout == n.stdout, f"ros2 {' '.join(verb)}: through the daemon\n{d.stdout}\nwithout\n{n.stdout}"
    listing, info = through[0].stdout.splitlines(), through[1].stdout
    assert (
        "/daemon_test/chatter [std_msgs/msg/String]" in listing and "/daemon_test/count [std_msgs/msg/Int64]" in listing
    )
    assert info.startswith("Type: std_msgs/msg/String\n\nPublisher count: 1\n\nNode name: daemon_test_peer\n"), info
    assert f"/{PEER}" in through[2].stdout.splitlines()
    assert f"/{PEER}:" in through[5].stdout.splitlines()
    # No writable runtime directory: one line on stderr, and the verb still answers.
    assert fallback.returncode == 0 and f"/{PEER}" in fallback_out.splitlines(), fallback_out + fallback_err
    (line,) = fallback_err.splitlines()
    assert line.startswith("The daemon is not available (") and "/dev/null/avgen" in line, line


class Burners:
    """One busy-looping process per core, so the graph is listed on a machine with no idle CPU."""

    def __init__(self) -> None:
        cores = min(len(os.sched_getaffinity(0)), 8)
        self.procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(cores)]

    def stop(self) -> None:
        for proc in self.procs:
            proc.kill()
            proc.wait()


def test_first_listing_of_a_busy_stack_has_every_topic_and_node(run_dir: Path, tmp_path: Path):
    t0 = time.monotonic()
    probe = Probe("_daemon_test_probe")  # hidden: not part of what `ros2 node list` must print
    nodes = [NodeProcess(pkg, exe, *ros_args, log_dir=tmp_path) for pkg, exe, *ros_args in STACK]
    expected_nodes = sorted(f"/{exe}" for _, exe, *_ in STACK)
    burners = None
    try:
        # The truth: what this process's node, running since before the nodes started, sees once
        # all five are up and their topics have stopped changing for 2 s.
        last: dict = {"topics": None, "since": time.monotonic()}

        def settled() -> bool:
            names = {f"/{n}" for n, _ in probe.node.get_node_names_and_namespaces()}
            topics = {t for t, _ in probe.node.get_topic_names_and_types()}
            if topics != last["topics"]:
                last.update(topics=topics, since=time.monotonic())
            dead = [n.name for n in nodes if not n.alive()]
            assert not dead, f"{dead} died:\n" + "\n".join(n.log()[-2000:] for n in nodes if not n.alive())
            return set(expected_nodes) <= names and time.monotonic() - last["since"] >= 2.0

        assert probe.spin_until(settled, 120), "the stack did not come up:\n" + "\n".join(n.log()[-800:] for n in nodes)
        topics = {t for t in last["topics"] if not any(part.startswith("_") for part in t.split("/"))}  # not hidden
        assert {"/camera/depth/image_raw", "/avgen/action", "/avgen/audio", "/odom", "/avgen/waypoint"} <= topics
        assert ros2("daemon", "status").stdout == "The daemon is not running\n"

        up_s = time.monotonic() - t0
        burners = Burners()
        start = time.monotonic()
        first = ros2("topic", "list")  # starts the daemon, answers once its graph has settled
        first_s = time.monotonic() - start
        start = time.monotonic()
        node_list = ros2("node", "list")
        node_s = time.monotonic() - start
        start = time.monotonic()
        direct = ros2("topic", "list", "--no-daemon")
        direct_s = time.monotonic() - start
        burners.stop()
        burners = None
        print(
            f"busy stack (up after {up_s:.1f} s): first topic list {first_s:.2f} s (starts the daemon), then node "
            f"list {node_s:.2f} s; topic list --no-daemon {direct_s:.2f} s"
        )

        log = daemon_log(run_dir)
        assert first.returncode == 0 and first.stderr == "", first.stderr
        assert topics <= set(first.stdout.splitlines()), f"missing {sorted(topics - set(first.stdout.split()))}\n{log}"
        # (a superset: another test run that drew the same domain id would add its nodes)
        assert set(expected_nodes) <= set(node_list.stdout.splitlines()), node_list.stdout + node_list.stderr + log
        # Without the daemon the verb waits until the graph has settled: complete as well.
        assert topics <= set(direct.stdout.splitlines()), (
            f"--no-daemon missing {sorted(topics - set(direct.stdout.split()))}"
        )
    finally:
        if burners is not None:
            burners.stop()
        for n in nodes:  # all at once: each takes a moment to shut down
            if n.alive():
                os.killpg(n.proc.pid, signal.SIGINT)
        for n in nodes:
            n.stop()
        probe.close()
