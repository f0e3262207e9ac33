"""The graph as a Nav2 user commands it: up through the lifecycle manager, every node `active [3]`
for `ros2 lifecycle get`, and episodes run as FindSound goals with `ros2 action send_goal`
(feedback, result, and a cancel mid-episode that stops the episode). Six node processes on this
test's isolated domain, with a seeded untrained AV-WaN: the agent need not be good, only act."""

from __future__ import annotations

import queue
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import torch
from ament_index_python.packages import get_package_share_directory
from rosgraph import ROS2, daemon_fixture

from avgen_bringup.episodes import EpisodeClient
from avgen_bringup.stack import managed_graph, node_specs
from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config

pytestmark = pytest.mark.dds
MAX_STEPS = 60
daemon = daemon_fixture()  # the ros2 daemon the listings start is stopped with the module
GOAL = "avgen_msgs/action/FindSound"


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("find_sound")
    torch.manual_seed(7)
    cfg = load_config("av_wan", "cpu")
    ckpt = checkpoint.save(tmp / "av_wan_seed7.pt", checkpoint.model_payload(build_policy(cfg), cfg))
    config_dir = Path(get_package_share_directory("avgen_bringup")) / "config"
    specs = node_specs(str(ckpt), config_dir, True, {"sim_node": {"sim.max_steps": str(MAX_STEPS)}})
    client = EpisodeClient("find_sound_test")
    g = managed_graph(specs, tmp / "logs", client, bond_timeout=10.0)
    try:
        g.start(120.0)
        assert client.spin_until(client.find_sound_client.server_is_ready, 30.0, g.poll)
        yield g, client, tmp / "logs"
    finally:
        g.stop()
        client.close()


def ros2(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROS2), *args], capture_output=True, text=True, timeout=timeout)


def test_every_node_is_active_for_ros2_lifecycle(graph) -> None:
    g, _, _ = graph
    for spec in g.supervisor.procs:
        r = ros2("lifecycle", "get", f"/{spec}")
        # the last line: Fast DDS may print a shared-memory port warning first when test runs overlap
        assert r.returncode == 0 and r.stdout.strip().splitlines()[-1] == "active [3]", (spec, r.stdout, r.stderr)
    r = ros2("lifecycle", "nodes", "--spin-time", "5")
    assert set(r.stdout.split()) >= {f"/{n}" for n in g.supervisor.procs}, r.stdout


def test_send_goal_prints_feedback_and_the_result(graph) -> None:
    g, _, _ = graph
    r = ros2("action", "send_goal", "/avgen/find_sound", GOAL, "{split: test_unheard, index: 0}", "--feedback")
    out = r.stdout
    assert r.returncode == 0, out + r.stderr
    assert "Goal accepted with ID:" in out and "Feedback:" in out, out
    assert re.search(r"steps: [1-9]", out), out
    result = out.split("Result:", 1)[1]
    assert "episode_id: test_unheard/0000" in result, result
    assert re.search(r"reason: (success|wrong_stop|max_steps)", result), result
    assert re.search(r"Goal finished with status: (SUCCEEDED|ABORTED)", out), out
    actions = int(re.search(r"actions: (\d+)", result).group(1))
    assert 0 < actions <= MAX_STEPS
    assert g.poll() == [] and g.events == []  # nothing died on the way


def test_a_cancel_mid_episode_stops_the_episode(graph) -> None:
    g, client, _ = graph
    proc = subprocess.Popen(
        [str(ROS2), "action", "send_goal", "/avgen/find_sound", GOAL, "{split: test_unheard, index: 1}", "-f"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True)
    reader.start()
    seen: list[str] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not any(s.startswith("Feedback:") for s in seen):
            try:  # until the episode runs: its first feedback (bounded, never a blocking read)
                seen.append(lines.get_nowait())
            except queue.Empty:
                client.spin_until(lambda: not lines.empty(), 0.5, g.poll)  # the manager keeps listening
        assert any(s.startswith("Feedback:") for s in seen), "".join(seen)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=10)  # the pipe is closed: everything it printed is queued
    while not lines.empty():
        seen.append(lines.get())
    out = "".join(seen)
    assert "Canceling goal..." in out and "Goal canceled." in out, out  # ros2cli's lines
    # the episode was stopped, not left running: the sim's last status says so
    assert client.spin_until(
        lambda: (
            client.status is not None and client.status.episode_id == "test_unheard/0001" and client.status.state == 2
        ),
        10.0,
    ), client.status
    assert client.status.reason == "aborted: stopped"
    assert client.status.step < MAX_STEPS
    # and the navigator takes the next goal
    r = client.find_sound("test_unheard", 2, 120.0, g.poll)
    assert r.episode_id == "test_unheard/0002" and r.reason in ("success", "wrong_stop", "max_steps"), r


def test_monitor_prints_every_nodes_health(graph) -> None:
    g, _, _ = graph
    r = ros2("run", "avgen_bringup", "monitor", "--once", "--nodes", "6", "--timeout", "60")
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    lines = lines[next(i for i, line in enumerate(lines) if line.split()[:3] == ["node", "level", "message"]) :]
    rows = {line.split()[0]: line for line in lines[1:]}
    assert set(rows) >= {f"/{n}" for n in g.supervisor.procs}, r.stdout
    assert "step:" in rows["/sim_node"] and "agent: av_wan" in rows["/policy_node"], r.stdout
    assert "Hz" in rows["/policy_node"], r.stdout  # its busiest input, with rate and latency
