"""A 2-process training that spends its time budget stops cleanly in both processes (before, only
process 0 checked the budget, so the other went on into the next update alone)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path


def test_two_process_training_stops_together_when_the_budget_is_spent(tmp_path: Path) -> None:
    out = tmp_path / "run"
    sets = ["train.nproc=2", "train.max_minutes=0.001", "env.num_scenes=2", "ppo.num_steps=4", "train.val_episodes=2"]
    r = subprocess.run(
        [sys.executable, "-m", "avgen_policy.tools.train", "--config", "av_wan", "--out", str(out)]
        + [arg for s in sets for arg in ("--set", s)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert "time budget of 0.001 min spent after 1 updates: stopping" in r.stdout + r.stderr
    rows = list(csv.DictReader((out / "train.csv").read_text().splitlines()))
    assert [row["update"] for row in rows] == ["1"] and int(rows[0]["decisions"]) == 2 * 8 * 4
    assert (out / "last.pt").exists() and (out / "val.csv").exists()
