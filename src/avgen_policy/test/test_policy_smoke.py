"""Smoke training: AV-GeN learns something in about two minutes on an easy episode set.

Four fixed short episodes (geodesic <= 6 m) in one training home; a small network; 100 PPO
updates of 4 envs x 16 decisions with constant learning rate. Asserts what a user relies on when
they start a real run: the AFSO loss goes down, the trainer writes its logs and checkpoint, and
the trained agent gets much closer to the sound than the same network before training.

A seeded RL run is reproducible only on one CPU's floating-point path (ATen, oneDNN and BLAS
pick their kernels by processor), so on another machine this is in effect another seed. The
checks are therefore margins over many episodes that every run crosses and no unlearned policy
does, not one run's success count: measured on a Xeon over seeds 0-2 with its own kernels and
seeds 0 and 3 with AVX2 kernels forced (as an EPYC has), the rolling training reward rose by
5.7 to 9.4 and the stochastic evaluation ended 3.4 to 4.1 m closer than the initial weights
(margins 3.0 and 1.5). With the learning rate at 0 both differences are exactly 0
(``test_smoke_checks_fail_when_nothing_is_learned``).
"""

from __future__ import annotations

import csv
import functools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from avgen_policy import checkpoint, evaluation
from avgen_policy.agent import Agent
from avgen_policy.config import load_config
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


REWARD_GAIN = 3.0  # the rolling training reward (50 episodes) rises at least this much
CLOSER = 1.5  # [m] the trained agent ends at least this much closer to the goal than its initial weights
EVAL_REPEATS = 10  # 4 episodes x 10, actions sampled: 40 episodes per agent


def learning_margins(run: Path, episodes, library, repeats: int = EVAL_REPEATS) -> tuple[float, float]:
    """(training reward gain, metres closer to the goal than the initial weights) of a run."""
    rows = list(csv.DictReader((run / "train.csv").read_text().splitlines()))
    reward = [float(r["reward"]) for r in rows]
    gain = float(np.nanmean(reward[-10:]) - np.nanmean(reward[:10]))

    def distance(ckpt: Path) -> float:
        with pytest.MonkeyPatch.context() as m:  # sampled actions: 40 different episodes, not 4 repeated
            m.setattr(evaluation, "Agent", functools.partial(Agent, deterministic=False))
            rows, _, _ = evaluation.evaluate(str(ckpt), episodes * repeats, num_envs=4, library=library, progress=False)
        return float(np.mean([r["distance_to_goal"] for r in rows]))

    return gain, distance(run / "init.pt") - distance(run / "last.pt")


def smoke_config(lr: float = 1e-3, steps: int = 16):
    return load_config(
        "av_gen",
        "cpu",
        {
            "ppo": {
                "num_envs": 4,
                "num_steps": steps,
                "updates": UPDATES,
                "lr": lr,
                "entropy_coef": 0.01,
                "clip": 0.2,
                "linear_decay": False,
            },
            # the SoundSpaces reward, not the cpu preset's denser one: pinned so that a change of
            # the preset's reward cannot silently change what this test measures
            "env": {"distance_reward_scale": 0.25, "wrong_stop_distance_scale": 0.0},
            "model": {"hidden": 64},
            "afso": {"batch": 64},
            "imitation": {"updates": 0},  # pure PPO: what this checks is that PPO learns
            # validation runs once at the end; it is not what this test checks
            "train": {"val_every": 10**6, "val_episodes": 4, "checkpoint_every": 50, "seed": 0},
        },
    )


def train(cfg, out: Path, episodes, updates: int | None = None) -> Path:
    trainer = Trainer(cfg, out, progress=False, episodes=episodes, max_updates=updates)
    out.mkdir(parents=True, exist_ok=True)
    trainer.save("init.pt")  # the initial weights: what "learned nothing" looks like
    trainer.run()
    return out


def test_smoke_training_learns(easy_episodes, tmp_path: Path) -> None:
    library, episodes = easy_episodes
    cfg = smoke_config()
    run = train(cfg, tmp_path / "run", episodes)

    rows = list(csv.DictReader((run / "train.csv").read_text().splitlines()))
    assert len(rows) == UPDATES
    afso = [float(r["afso_loss"]) for r in rows]
    assert np.mean(afso[-10:]) < np.mean(afso[:10]) - 0.5, (afso[:10], afso[-10:])
    assert all(np.isfinite(float(r["policy_loss"])) and np.isfinite(float(r["value_loss"])) for r in rows)

    payload, loaded_cfg = checkpoint.load(run / "last.pt", expect_agent="av_gen")
    assert loaded_cfg == cfg and payload["update"] == UPDATES

    gain, closer = learning_margins(run, episodes, library)
    assert gain > REWARD_GAIN, f"training reward rose by {gain:.2f} only (margin {REWARD_GAIN})"
    assert closer > CLOSER, f"the trained agent ends only {closer:.2f} m closer than its initial weights"


def test_smoke_checks_fail_when_nothing_is_learned(easy_episodes, tmp_path: Path) -> None:
    """The same checks on a trainer that cannot learn (learning rate 0): neither margin is met,
    so the smoke test fails on a broken trainer instead of passing by luck."""
    library, episodes = easy_episodes
    short = [replace(e, max_steps=100) for e in episodes]  # a frozen policy walks to the step limit: keep it short
    run = train(smoke_config(lr=0.0, steps=8), tmp_path / "frozen", short, updates=20)
    gain, closer = learning_margins(run, short, library, repeats=2)  # equal weights: any number of episodes shows it
    assert closer == 0.0  # the very same weights: the same sampled episodes
    assert gain < REWARD_GAIN, gain
