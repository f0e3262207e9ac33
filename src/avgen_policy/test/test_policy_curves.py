"""Learning curves: the plateau test on curves whose answer is known, the logs a run folder must
have, and the tool's figure, JSON and errors."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from avgen_policy.curves import RunLogError, load_run, plateau, window_means


def write_run(folder: Path, reward: np.ndarray, val_updates: tuple[int, ...] = ()) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / "train.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["update", "decisions", "elapsed_s", "reward", "sr", "spl", "entropy"])
        for i, r in enumerate(reward, start=1):
            w.writerow([i, 256 * i, 6.0 * i, r, 0.1, 0.05, 3.0])
    if val_updates:
        with (folder / "val.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["update", "decisions", "elapsed_s", "episodes", "spl", "sr", "sna", "distance_to_goal"])
            for u in val_updates:
                w.writerow([u, 256 * u, 6.0 * u, 50, 0.01, 0.02, 0.01, 7.0])
    return folder


def noisy(curve: np.ndarray, seed: int = 0, scale: float = 0.05) -> np.ndarray:
    return curve + np.random.default_rng(seed).normal(0.0, scale, len(curve))


def test_window_means_ignore_updates_before_any_episode_ended() -> None:
    values = np.array([np.nan, np.nan, 1.0, 3.0, 5.0, 7.0, 9.0])
    np.testing.assert_allclose(window_means(values, 2), [np.nan, 2.0, 6.0])  # the partial last window dropped


def test_a_curve_that_flattens_has_reached_its_plateau(tmp_path: Path) -> None:
    updates = np.arange(400)
    reward = noisy(-8.0 + 9.0 * (1.0 - np.exp(-updates / 60.0)))  # 95 % of its gain by update 180
    result = plateau(load_run(write_run(tmp_path / "r", reward)))
    assert result["reached"] is True and result["last_window_share"] < 0.05
    assert 101 <= result["plateau_from_update"] <= 201, result
    assert result["plateau_from_elapsed_s"] == 6.0 * result["plateau_from_update"]


def test_a_steadily_rising_curve_has_not(tmp_path: Path) -> None:
    reward = noisy(np.linspace(-8.0, 1.0, 400))
    result = plateau(load_run(write_run(tmp_path / "r", reward)))
    assert result["reached"] is False and result["plateau_from_update"] is None
    assert 0.10 < result["last_window_share"] < 0.20  # 1/7 of the gain per window of 8
    assert "at most 5 %" in result["why"]


def test_a_run_that_never_improved_is_no_plateau(tmp_path: Path) -> None:
    reward = noisy(np.linspace(0.0, -3.0, 200))
    result = plateau(load_run(write_run(tmp_path / "r", reward)))
    assert result["reached"] is False and "has not learned" in result["why"]


def test_too_short_a_run_says_so(tmp_path: Path) -> None:
    result = plateau(load_run(write_run(tmp_path / "r", np.zeros(120))))
    assert result["reached"] is False and "fewer than 3 windows" in result["why"]


def test_logs_that_cannot_be_curves_are_refused(tmp_path: Path) -> None:
    with pytest.raises(RunLogError, match=r"no train\.csv"):
        load_run(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "train.csv").write_text("update,reward\n")
    with pytest.raises(RunLogError, match="no training rows"):
        load_run(tmp_path / "empty")
    twice = write_run(tmp_path / "twice", np.zeros(3))
    with (twice / "train.csv").open("a") as f:
        f.write("2,512,12.0,0.0,0.1,0.05,3.0\n")
    with pytest.raises(RunLogError, match="appears twice"):
        load_run(twice)
    with pytest.raises(RunLogError, match="no column 'nope'"):
        plateau(load_run(write_run(tmp_path / "r", np.zeros(200))), key="nope")


def run_tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "avgen_policy.tools.learning_curves", *args], capture_output=True, text=True, timeout=120
    )


def test_tool_draws_and_reports_every_run(tmp_path: Path) -> None:
    a = write_run(tmp_path / "a", noisy(np.linspace(-8.0, 1.0, 200)), val_updates=(100, 200))
    b = write_run(tmp_path / "b", noisy(np.full(150, -2.0), seed=1))
    r = run_tool(str(a), str(b), "--window", "25", "--x", "minutes", "--json", str(tmp_path / "out" / "c.json"))
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result == json.loads((tmp_path / "out" / "c.json").read_text())
    assert Path(result["figure"]) == a / "curves.png" and (a / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    first, second = result["runs"]
    assert (first["run"], first["updates"], first["decisions"], first["minutes"]) == ("a", 200, 51200, 20.0)
    assert [v["update"] for v in first["validation"]] == [100, 200] and second["validation"] == []
    assert len(first["plateau"]["window_means"]) == 8 and first["plateau"]["window"] == 25


@pytest.mark.parametrize(
    ("args", "needle"),
    [(["nowhere"], "nowhere: no train.csv"), (["--window", "0", "x"], "--window must be at least 1")],
)
def test_tool_bad_input_is_a_clear_error(args: list[str], needle: str) -> None:
    r = run_tool(*args)
    assert r.returncode == 1 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_run_that_imitated_throughout_is_judged_by_its_label_accuracy():
    """A DAgger run's training reward falls as beta does; its label accuracy is what learning moves."""
    from avgen_policy.tools.ship_model import plateau_key

    assert plateau_key({"imitation": {"updates": 450}}, 425) == "imitation_accuracy"
    assert plateau_key({"imitation": {"updates": 200}}, 300) == "reward"  # PPO after the warm start
    assert plateau_key({"imitation": {"updates": 0}}, 300) == "reward"
    assert plateau_key({}, 300) == "reward"
