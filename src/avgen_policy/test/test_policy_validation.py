"""Validation during training: with DD-PPO each process runs its share of the episodes, and
together the shares are exactly the episodes (and rows) one process would run."""

from __future__ import annotations

from pathlib import Path

from avgen_policy.config import load_config
from avgen_policy.trainer import Trainer, validation_rows


def test_the_processes_shares_of_validation_are_the_single_process_rows(tmp_path: Path) -> None:
    cfg = load_config(
        "av_wan",
        "cpu",
        {"env": {"num_scenes": 2, "max_steps": 40}, "ppo": {"num_steps": 4}, "train": {"val_episodes": 3}},
    )
    trainer = Trainer(cfg, tmp_path, progress=False)
    whole = validation_rows(trainer)
    shares = [validation_rows(trainer, rank, 2) for rank in range(2)]
    assert [len(s) for s in shares] == [2, 1]
    assert [r["episode_id"] for r in whole] == [r["episode_id"] for r in (shares[0][0], shares[1][0], shares[0][1])]

    def by_id(rows: list[dict]) -> list[dict]:
        return sorted(rows, key=lambda r: r["episode_id"])

    assert by_id(shares[0] + shares[1]) == by_id(whole)  # the same metrics and action sequences
    assert validation_rows(trainer, 3, 4) == []  # more processes than episodes: nothing to run
    assert trainer.policy.training  # back in training mode afterwards
