"""Smoke training: PPO on AV-GeN learns, by margins that hold on any machine (``smoke.py``
says how they were measured)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from smoke import CLOSER, REWARD_GAIN, UPDATES, learning_margins, make_easy_episodes, smoke_config, train

from avgen_policy import checkpoint


@pytest.fixture(scope="module")
def easy_episodes():
    return make_easy_episodes()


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
