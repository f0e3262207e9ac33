"""Smoke training: AV-GeN learns something in about a minute on an easy episode set.

Four fixed short episodes (geodesic <= 6 m) in one training home; a small network; 100 PPO
updates of 4 envs x 16 decisions with constant learning rate. Asserts what a user relies on when
they start a real run: the AFSO loss goes down, the trainer writes its logs and checkpoint, and
the trained agent beats the random agent on the episodes it trained on.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from avgen_policy import checkpoint
from avgen_policy.config import load_config
from avgen_policy.evaluation import evaluate
from avgen_policy.trainer import Trainer
from avgen_sim import sounds
from avgen_sim.episodes import sample_episode
from avgen_sim.world import SceneLibrary

UPDATES = 100


@pytest.fixture(scope="module")
def easy_episodes():
    library = SceneLibrary()
    entry = library.get("home-v1-00046")
    rng = np.random.default_rng(0)
    episodes = []
    while len(episodes) < 4:
        ep = sample_episode(entry, rng, sounds.split_ids("train")[:4], f"easy/{len(episodes)}")
        if ep.geodesic <= 6.0:
            episodes.append(ep)
    return library, episodes


def test_smoke_training_learns(easy_episodes, tmp_path: Path) -> None:
    library, episodes = easy_episodes
    cfg = load_config(
        "av_gen",
        "cpu",
        {
            "ppo": {
                "num_envs": 4,
                "num_steps": 16,
                "updates": UPDATES,
                "lr": 1e-3,
                "entropy_coef": 0.01,
                "clip": 0.2,
                "linear_decay": False,
            },
            # the SoundSpaces reward, not the cpu preset's denser one: pinned so that a change of
            # the preset's reward cannot silently change what this test measures
            "env": {"distance_reward_scale": 0.25, "wrong_stop_distance_scale": 0.0},
            "model": {"hidden": 64},
            "afso": {"batch": 64},
            "train": {"val_every": 10**6, "checkpoint_every": 50, "seed": 0},
        },
    )
    trainer = Trainer(cfg, tmp_path / "run", progress=False, episodes=episodes)
    trainer.run()

    rows = list(csv.DictReader((tmp_path / "run" / "train.csv").read_text().splitlines()))
    assert len(rows) == UPDATES
    afso = [float(r["afso_loss"]) for r in rows]
    assert np.mean(afso[-10:]) < np.mean(afso[:10]) - 0.5, (afso[:10], afso[-10:])
    assert all(np.isfinite(float(r["policy_loss"])) and np.isfinite(float(r["value_loss"])) for r in rows)

    payload, loaded_cfg = checkpoint.load(tmp_path / "run" / "last.pt", expect_agent="av_gen")
    assert loaded_cfg == cfg and payload["update"] == UPDATES

    trained, _, _ = evaluate(
        str(tmp_path / "run" / "last.pt"), episodes * 5, num_envs=4, library=library, progress=False
    )
    random, _, _ = evaluate("random", episodes * 5, num_envs=4, library=library, progress=False, seed=0)
    sr_trained = np.mean([r["success"] for r in trained])
    sr_random = np.mean([r["success"] for r in random])
    dist_trained = np.mean([r["distance_to_goal"] for r in trained])
    dist_random = np.mean([r["distance_to_goal"] for r in random])
    assert sr_trained > sr_random, (sr_trained, sr_random)
    assert dist_trained < dist_random, (dist_trained, dist_random)
