"""The whole node graph, end to end: five ``ros2 run`` processes on this test's isolated domain,
driven by ``ros2 run avgen_bringup stack``.

- equivalence: the graph takes exactly the actions the in-process evaluator takes, for the same
  checkpoint, episode and seed, and reports the same metrics;
- each node type killed mid-episode (SIGKILL, at a random step) is restarted and brought back to
  active by the lifecycle manager, and every episode ends on its own or with a reason that names
  the fault, never by a timeout (the quick variant of test_faults); a node that stops answering
  (SIGSTOP: no heartbeats) is killed and restarted the same way, and its episode ends normally.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
import stackfaults
import torch

from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config
from avgen_policy.evaluation import evaluate
from avgen_sim.episodes import load_split

ROOT = Path(__file__).resolve().parents[1]
ROS2 = ROOT / "tools" / "bin" / "ros2"
SPLIT, INDEX, MAX_STEPS = "test_unheard", 3, 40


@pytest.fixture(scope="module")
def av_wan_checkpoint(tmp_path_factory) -> Path:
    """An untrained but fixed AV-WaN (seeded weights): equivalence does not need a good agent,
    only a deterministic one."""
    torch.manual_seed(7)
    cfg = load_config("av_wan", "cpu")
    policy = build_policy(cfg)
    return checkpoint.save(tmp_path_factory.mktemp("ckpt") / "av_wan_seed7.pt", checkpoint.model_payload(policy, cfg))


def run_stack(
    ckpt: Path, out: Path, *extra: str, timeout: float = 240.0, while_running=None
) -> tuple[subprocess.CompletedProcess | None, dict]:
    cmd = [
        str(ROS2),
        "run",
        "avgen_bringup",
        "stack",
        "--episodes",
        "1",
        "--split",
        SPLIT,
        "--start",
        str(INDEX),
        "--checkpoint",
        str(ckpt),
        "--out",
        str(out),
        "--no-pictures",
        "--episode-timeout",
        "150",
        "--param",
        f"sim_node:sim.max_steps={MAX_STEPS}",
        *extra,
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        if while_running is not None:
            while_running(proc)
        stdout, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, _ = proc.communicate()
        pytest.fail(f"the stack hung (> {timeout:.0f} s):\n{stdout[-3000:]}\n{logs(out)}")
    result = subprocess.CompletedProcess(cmd, proc.returncode, stdout, "")
    assert proc.returncode == 0, f"stack failed ({proc.returncode}):\n{stdout[-3000:]}\n{logs(out)}"
    return result, json.loads((out / "episodes.json").read_text())


def logs(out: Path) -> str:
    return "\n".join(f"--- {p.name}\n{p.read_text()[-1500:]}" for p in sorted((out / "logs").glob("*.log")))


def test_node_graph_takes_the_evaluators_actions(av_wan_checkpoint: Path, tmp_path: Path) -> None:
    episode = replace(load_split(SPLIT)[INDEX], max_steps=MAX_STEPS)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # policy_node's default: the same kernels, so argmax near-ties fall the same way
    try:
        rows, _, agent = evaluate(str(av_wan_checkpoint), [episode], num_envs=1, seed=0, progress=False)
    finally:
        torch.set_num_threads(threads)
    expected = rows[0]
    assert agent == "av_wan" and len(expected["actions"]) == expected["num_actions"] > 0

    result, report = run_stack(av_wan_checkpoint, tmp_path / "stack")
    (row,) = report["rows"]
    assert "graph up" in result.stdout and "episode test_unheard/" in result.stdout
    assert row["reason"] in ("success", "wrong_stop", "max_steps"), row
    assert row["actions"] == expected["actions"]
    for key in ("success", "spl", "sna", "soft_spl", "distance_to_goal", "num_actions", "collisions"):
        assert row[key] == pytest.approx(expected[key], abs=1e-5), key
    assert report["restarts"] == []


QUICK_KILLS = int(os.environ.get("AVGEN_QUICK_KILLS", "1"))  # per node type in make test (test_faults: 20)


def test_every_node_killed_mid_episode_is_restarted_and_no_episode_hangs(
    av_wan_checkpoint: Path, tmp_path: Path, record_property
) -> None:
    """The quick variant of test_faults' campaign (stackfaults.check_kill_campaign): each node type
    SIGKILLed at a random step of a running episode, one after the other. Each is re-activated
    within the bound, and every episode ends on its own (success, wrong_stop, max_steps) or with a
    reason naming the fault (sim_node or navigator_node restarted mid-episode), never by a timeout."""
    seed = int(os.environ.get("AVGEN_FAULT_SEED", "23"))
    stackfaults.check_kill_campaign(
        av_wan_checkpoint, tmp_path / "stack", QUICK_KILLS, seed, MAX_STEPS, SPLIT, INDEX, record_property, "[quick] "
    )


def test_stuck_node_is_killed_restarted_reactivated_and_the_episode_ends(
    av_wan_checkpoint: Path, tmp_path: Path
) -> None:
    out = tmp_path / "stack"
    victim = "occupancy_node"

    def stop_mid_episode(proc: subprocess.Popen) -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:  # wait until the episode runs
            log = out / "logs" / "sim_node.log"
            if log.exists() and "episode test_unheard" in log.read_text():
                break
            time.sleep(0.1)
        pids = stackfaults.node_pids(victim)
        assert pids, f"no {victim} process found"
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)

    result, report = run_stack(av_wan_checkpoint, out, "--bond-timeout", "5", while_running=stop_mid_episode)
    (row,) = report["rows"]
    events = report["restarts"]
    assert f"{victim}: no heartbeat for 5 s; killed" in events, events  # the bond: no heartbeat
    assert any(e.startswith(f"{victim}: killed by signal SIGKILL") and "restarting in" in e for e in events), events
    assert any(e.startswith(f"{victim}: restarted") for e in events), events
    assert f"{victim}: re-activated" in events, events
    assert row["reason"] in ("success", "wrong_stop", "max_steps"), row  # completed, not timed out
    assert result.returncode == 0


def test_bad_checkpoint_fails_before_starting_nodes(tmp_path: Path) -> None:
    bad = tmp_path / "broken.pt"
    bad.write_bytes(b"not a checkpoint")
    r = subprocess.run(
        [str(ROS2), "run", "avgen_bringup", "stack", "--checkpoint", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "broken.pt" in r.stderr
    assert not (tmp_path / "o" / "logs").exists()


def test_bad_param_override_is_a_clear_error(av_wan_checkpoint: Path, tmp_path: Path) -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "avgen_bringup.stack",
            "--checkpoint",
            str(av_wan_checkpoint),
            "--param",
            "simnode:sim.max_steps=3",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "unknown node 'simnode'" in r.stderr
