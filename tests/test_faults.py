"""Fault injection into the whole node graph (``make test-faults``; marked ``faults``).

- Node kills: every node type SIGKILLed ``AVGEN_FAULT_KILLS`` times (default 20) at random steps
  of running episodes, sim_node included (a sim restarted mid-episode). Each is restarted and
  re-activated; every episode is counted once and ends on its own or with a reason that names
  the fault; nothing waits past its bound (stackfaults.check_kill_campaign). test_stack runs
  the same with one kill per node type.
- A restarted policy acts as the policy would from its state: policy_node SIGKILLed mid-episode
  comes back with a cleared memory, and the episode's actions are exactly the in-process
  evaluator's with the memory cleared before one decision (``evaluate(forget_at=...)``).
- Message faults: ``AVGEN_FAULTS`` (avgen_ros.faults, the nodes' test hook) drops, duplicates and
  delays a share of the messages every node receives, on every topic. The graph still takes
  exactly the in-process evaluator's actions (test_stack's equivalence), since every input is
  stamped and a lost one is sent again (the sim's republish, the planner's retry) rather than
  skipped.

Each test records one summary line per fault class; the session prints them at the end.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import replace
from pathlib import Path

import pytest
import stackfaults
import torch

from avgen_policy import checkpoint
from avgen_policy.builders import build_library, build_policy
from avgen_policy.config import load_config
from avgen_policy.evaluation import evaluate
from avgen_sim.episodes import load_split

pytestmark = [pytest.mark.faults, pytest.mark.dds]
SPLIT, INDEX = "test_unheard", 3
KILLS = int(os.environ.get("AVGEN_FAULT_KILLS", "20"))  # per node type
MESSAGE_FAULTS = os.environ.get("AVGEN_FAULT_MESSAGES", "drop:0.05,dup:0.05,delay:0.05,delay_ms:50,seed:5")


@pytest.fixture(scope="module")
def av_wan_checkpoint(tmp_path_factory) -> Path:
    """test_stack's fixed, untrained AV-WaN (seeded weights): deterministic is all that matters."""
    torch.manual_seed(7)
    cfg = load_config("av_wan", "cpu")
    policy = build_policy(cfg)
    return checkpoint.save(tmp_path_factory.mktemp("ckpt") / "av_wan_seed7.pt", checkpoint.model_payload(policy, cfg))


def test_nodes_killed_again_and_again_are_restarted_and_no_episode_hangs(
    av_wan_checkpoint: Path, tmp_path: Path, record_property
) -> None:
    seed = int(os.environ.get("AVGEN_FAULT_SEED", "2023"))
    stackfaults.check_kill_campaign(
        av_wan_checkpoint, tmp_path / "stack", KILLS, seed, 30, SPLIT, INDEX, record_property, ""
    )


def test_a_restarted_policy_acts_as_the_policy_from_its_cleared_memory(tmp_path: Path, record_property) -> None:
    """With the shipped, trained AV-WaN: the untrained seeded one's actions do not depend on its
    memory (clearing it changes nothing), so it could not tell a restart from no fault."""
    import random

    av_wan_checkpoint = "av_wan"

    max_steps, rng = 40, random.Random(int(os.environ.get("AVGEN_FAULT_SEED", "2023")))
    watch = stackfaults.EpisodeWatch()
    args = ["--episodes", "1", "--split", SPLIT, "--start", str(INDEX), "--checkpoint", str(av_wan_checkpoint)]
    args += ["--no-pictures", "--episode-timeout", "240", "--param", f"sim_node:sim.max_steps={max_steps}"]
    run = stackfaults.StackRun(args, tmp_path / "stack")
    try:
        campaign = stackfaults.kill_campaign(run, watch, ["policy_node"], rng, 15, recover_timeout=90)
        code = run.finish(300)
    finally:
        run.kill()
        watch.close()
    assert code == 0 and [k.outcome for k in campaign.kills] == ["survived"], f"{campaign.kills}\n{run.tail()}"
    (row,) = json.loads((tmp_path / "stack" / "episodes.json").read_text())["rows"]
    assert row["reason"] in stackfaults.COMPLETED, row
    episode = replace(load_split(SPLIT)[INDEX], max_steps=max_steps)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # policy_node's default
    try:
        cfg = load_config("av_wan", "cpu")
        library = build_library(cfg)

        def actions(*forget: int) -> str:
            rows, _, _ = evaluate(
                str(av_wan_checkpoint), [episode], 1, library, seed=0, progress=False, forget_at=forget
            )
            return rows[0]["actions"]

        uninterrupted = actions()
        matched = next((j for j in range(1, len(uninterrupted)) if actions(j) == row["actions"]), None)
    finally:
        torch.set_num_threads(threads)
    kill = campaign.kills[0]
    record_property(
        "fault summary",
        f"policy restarts: 1 at step {kill.step}: actions = the evaluator's with the memory cleared before decision "
        f"{matched}; the uninterrupted run's actions {'differ' if uninterrupted != row['actions'] else 'are the same'}",
    )
    assert matched is not None, (row["actions"], uninterrupted)
    assert row["actions"][: kill.step] == uninterrupted[: kill.step]  # before the fault: the same run


def test_dropped_duplicated_and_delayed_messages_change_no_action(
    av_wan_checkpoint: Path, tmp_path: Path, record_property
) -> None:
    episodes = 2
    eps = [replace(e, max_steps=30) for e in load_split(SPLIT)[INDEX : INDEX + episodes]]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # policy_node's default: the same kernels, so argmax near-ties fall the same way
    try:
        expected, _, _ = evaluate(str(av_wan_checkpoint), eps, num_envs=1, seed=0, progress=False)
    finally:
        torch.set_num_threads(threads)
    out = tmp_path / "stack"
    args = ["--episodes", str(episodes), "--split", SPLIT, "--start", str(INDEX), "--checkpoint"]
    args += [
        str(av_wan_checkpoint),
        "--no-pictures",
        "--episode-timeout",
        "240",
        "--param",
        "sim_node:sim.max_steps=30",
    ]
    run = stackfaults.StackRun(args, out, env={"AVGEN_FAULTS": MESSAGE_FAULTS})
    try:
        code = run.finish(600)
    finally:
        run.kill()
    assert code == 0, f"{run.tail()}\n{stackfaults.logs(out)}"
    report = json.loads((out / "episodes.json").read_text())
    counts = injected(out)
    same = sum(r["actions"] == e["actions"] for r, e in zip(report["rows"], expected, strict=True))
    record_property(
        "fault summary",
        f"message faults ({MESSAGE_FAULTS}): {counts['messages']} messages to the nodes: {counts['dropped']} dropped, "
        f"{counts['duplicated']} duplicated, {counts['delayed']} delayed; episodes: {len(report['rows'])} "
        f"same actions as the evaluator: {same}",
    )
    assert counts["dropped"] > 0 and counts["duplicated"] > 0 and counts["delayed"] > 0, counts
    for row, exp in zip(report["rows"], expected, strict=True):
        assert row["reason"] in stackfaults.COMPLETED, row
        assert row["actions"] == exp["actions"], (row, exp)
        for key in ("success", "spl", "num_actions", "collisions"):
            assert row[key] == pytest.approx(exp[key], abs=1e-5), key
    assert report["restarts"] == []


def injected(out: Path) -> dict[str, int]:
    """The fault hook's counts, summed over the nodes (each prints them when it is destroyed)."""
    total = {"messages": 0, "dropped": 0, "duplicated": 0, "delayed": 0}
    pattern = re.compile(r"AVGEN_FAULTS: (\d+) messages: (\d+) dropped, (\d+) duplicated, (\d+) delayed")
    for log in (out / "logs").glob("*.log"):
        for m in pattern.finditer(log.read_text()):
            for key, value in zip(total, m.groups(), strict=True):
                total[key] += int(value)
    return total
