"""The smoke training shared by ``test_policy_smoke.py`` and ``test_policy_smoke_frozen.py``
(two files, so that ``make test``'s two workers run them side by side).

Smoke training: AV-GeN learns something in about two minutes on an easy episode set.

Four fixed short episodes (geodesic <= 6 m) in one training home; a small network; 100 PPO
updates of 4 envs x 16 decisions with constant learning rate. Asserts what a user relies on when
they start a real run: the AFSO loss goes down, the trainer writes its logs and checkpoint, and
the trained agent gets much closer to the sound than the same network before training.

A seeded RL run is reproducible only on one CPU's floating-point path (ATen, oneDNN and BLAS
pick their kernels by processor), so on another machine this is in effect another seed. The
checks are therefore margins over many episodes that every run crosses and no unlearned policy
does, not one run's success count (margins 3.0 and 1.5): measured on a 2-core AMD EPYC (AVX2)
over seeds 0-2, the rolling training reward rose by 4.6 to 6.4 and the stochastic evaluation
ended 2.75 to 4.25 m closer than the initial weights, learning from about update 30. (With STOP
at the network's default bias the same seed 0 had only begun to learn at update 90 there; a Xeon
had measured 5.7-9.4 and 3.4-4.1 m with that bias.) With the learning rate at 0 the distance
difference is exactly 0 and the reward gain below the margin
(``test_smoke_checks_fail_when_nothing_is_learned``).
"""

from __future__ import annotations

import csv
import functools
from pathlib import Path

import numpy as np
import pytest

from avgen_policy import evaluation
from avgen_policy.agent import Agent
from avgen_policy.config import load_config
from avgen_policy.trainer import Trainer
from avgen_sim import sounds
from avgen_sim.episodes import sample_episode
from avgen_sim.world import SceneLibrary

UPDATES = 100


def make_easy_episodes():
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
            # STOP starts as likely as a waypoint (the network's default is -1.5): with -1.5 the first
            # successes, and the learning with them, came only at updates 80-100, on an AMD EPYC too
            # late for the margins (gain 0.53, 1.25 m closer at update 100, seed 0)
            "model": {"hidden": 64, "stop_bias": 0.0},
            "afso": {"batch": 64},
            "imitation": {"updates": 0},  # pure PPO: what this checks is that PPO learns
            "augment": {"generated": 0.0},  # the thesis' augmentation only, as the margins were measured
            # no validation (``train`` turns off the one at the end): it is not what this test checks
            "train": {"val_every": 10**6, "val_episodes": 4, "checkpoint_every": 50, "seed": 0},
        },
    )


def train(cfg, out: Path, episodes, updates: int | None = None) -> Path:
    trainer = Trainer(cfg, out, progress=False, episodes=episodes, max_updates=updates)
    # no validation at the end (4 val_unheard episodes of up to 500 steps): the checks are on
    # train.csv and on last.pt, whose weights validation cannot change
    trainer.validate_at_end = False
    out.mkdir(parents=True, exist_ok=True)
    trainer.save("init.pt")  # the initial weights: what "learned nothing" looks like
    trainer.run()
    return out
