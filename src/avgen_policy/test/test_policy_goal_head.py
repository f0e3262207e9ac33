"""The auxiliary goal head of the cpu recipe: its target (where the goal is, in the agent's own
frame), its loss, and a trainer that learns it without the target ever reaching the policy."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import torch

from avgen_common.config import ConfigError
from avgen_policy import checkpoint
from avgen_policy.agent import to_tensors
from avgen_policy.builders import build_policy
from avgen_policy.checkpoint import CheckpointError
from avgen_policy.config import load_config
from avgen_policy.evaluation import evaluate
from avgen_policy.ppo import goal_head_loss
from avgen_policy.trainer import Trainer
from avgen_policy.waypoint_env import LowLevelEnv
from avgen_sim.episodes import load_split
from avgen_sim.navgraph import TURN_LEFT
from avgen_sim.world import SceneLibrary


def test_goal_target_is_the_goal_in_the_agents_frame_rep103():
    """Distance is the straight line to the sound; a left turn (+90 deg yaw, REP-103) moves the
    goal's bearing by -90 deg; the target is never a policy input."""
    eps = load_split("val_unheard")[:3]
    env = LowLevelEnv(SceneLibrary(), eps, 3, autoreset=False, goal_labels=True)
    obs = env.reset(eps)
    goal = obs["goal"]
    assert goal.shape == (3, 3) and goal.dtype == np.float32
    np.testing.assert_allclose(np.hypot(goal[:, 0], goal[:, 1]), 1.0, atol=1e-6)
    pose = env.core.map_pose()
    for e, ep in enumerate(eps):
        dist = np.hypot(ep.goal[0] - pose[e, 0], ep.goal[1] - pose[e, 1])
        assert goal[e, 2] == pytest.approx(np.log1p(dist), abs=1e-5)
        bearing = np.arctan2(ep.goal[1] - pose[e, 1], ep.goal[0] - pose[e, 0]) - pose[e, 2]
        assert np.arctan2(goal[e, 1], goal[e, 0]) == pytest.approx(np.angle(np.exp(1j * bearing)), abs=1e-5)
    before = np.arctan2(goal[:, 1], goal[:, 0])
    obs, *_ = env.step(np.full(3, TURN_LEFT))
    after = np.arctan2(obs["goal"][:, 1], obs["goal"][:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (after - before))), -np.pi / 2, atol=1e-5)
    np.testing.assert_allclose(obs["goal"][:, 2], goal[:, 2], atol=1e-6)  # turning on the spot
    assert "goal" not in to_tensors(obs)


def test_goal_loss_is_zero_when_right_and_the_bearing_error_is_in_degrees():
    target = torch.tensor([[[1.0, 0.0, 2.0], [0.0, 1.0, 0.5]]])
    loss, err = goal_head_loss(target.clone(), target)
    assert float(loss) == 0.0 and float(err) == pytest.approx(0.0, abs=1e-5)
    opposite = target.clone()
    opposite[..., :2] *= -1
    loss, err = goal_head_loss(opposite, target)
    assert float(err) == pytest.approx(180.0, abs=1e-4)
    assert float(loss) == pytest.approx(4.0)  # (2^2 + 0) per sample on cos / sin, distance right


def test_goal_coef_without_the_head_is_a_config_error():
    with pytest.raises((ValueError, ConfigError), match=r"model\.goal_head"):
        load_config("av_wan", "cpu", {"ppo": {"goal_coef": 1.0}})


def test_trainer_learns_the_goal_head(tmp_path: Path):
    """A supervised problem every run solves: on two fixed episodes the goal loss falls, and the
    bearing error is logged per update."""
    eps = load_split("val_unheard")[:2]  # a study, not model selection: any fixed episodes do
    cfg = load_config(
        "av_wan",
        "cpu",
        {
            "ppo": {"num_envs": 2, "num_steps": 8, "updates": 12, "lr": 1e-3, "minibatches": 1, "goal_coef": 1.0},
            "imitation": {"updates": 0},
            "model": {"hidden": 32, "goal_head": True},
            "train": {"val_every": 10**6, "val_episodes": 2, "checkpoint_every": 50, "nproc": 1},
        },
    )
    Trainer(cfg, tmp_path, progress=False, episodes=eps).run()
    rows = list(csv.DictReader((tmp_path / "train.csv").read_text().splitlines()))
    loss = [float(r["goal_loss"]) for r in rows]
    assert len(loss) == 12 and all(np.isfinite(loss))
    assert np.mean(loss[-3:]) < 0.8 * np.mean(loss[:3]), loss  # 1.21 against 1.73 measured
    assert all(0.0 <= float(r["goal_bearing_error"]) <= 180.0 for r in rows)


def test_walking_to_the_true_goal_finds_the_sound():
    """The goal-greedy reference agent: the agent's own maps, mask and planner, walking to the
    waypoint nearest the true goal. Near the oracle (24 val_unheard episodes: SR 96 %, SPL 0.85),
    so an agent that localised the sound would find it."""
    rows, _, kind = evaluate("goal_greedy", load_split("val_unheard")[:4], num_envs=4, progress=False)
    assert kind == "goal_greedy" and len(rows) == 4
    assert sum(r["success"] for r in rows) >= 3, rows


def test_goal_greedy_follows_the_goal_head_and_needs_one(tmp_path: Path):
    eps = load_split("val_unheard")[:2]
    with pytest.raises(CheckpointError, match="needs a waypoint agent with a goal head"):
        evaluate("av_gen", eps, num_envs=2, progress=False, goal_greedy=True)
    cfg = load_config("av_wan", "cpu", {"model": {"hidden": 32, "goal_head": True}, "ppo": {"goal_coef": 1.0}})
    torch.manual_seed(0)
    checkpoint.save(tmp_path / "goal.pt", checkpoint.model_payload(build_policy(cfg), cfg))
    greedy, _, _ = evaluate(str(tmp_path / "goal.pt"), eps, num_envs=2, progress=False, goal_greedy=True)
    actor, _, _ = evaluate(str(tmp_path / "goal.pt"), eps, num_envs=2, progress=False)
    assert len(greedy) == len(actor) == 2
    assert [r["actions"] for r in greedy] != [r["actions"] for r in actor]  # another rule chose the waypoints
