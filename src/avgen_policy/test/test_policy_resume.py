"""--resume continues a killed run: the counters, the schedule and the weights go on from last.pt,
and train.csv / val.csv (and TensorBoard) keep one row per update even when the run died between
two checkpoints."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from avgen_common.config import ConfigError
from avgen_policy import checkpoint
from avgen_policy.config import load_config
from avgen_policy.trainer import Trainer, check_run_folder, drop_rows_after


def _overrides() -> dict:
    return {
        "env": {"num_scenes": 2, "max_steps": 40},
        "ppo": {"num_envs": 2, "num_steps": 4, "minibatches": 1, "updates": 10},
        "model": {"hidden": 16},
        "train": {"val_every": 3, "val_episodes": 2, "checkpoint_every": 2, "nproc": 1},
    }


def _cfg():
    return load_config("av_wan", "cpu", _overrides())


def _rows(path: Path) -> list[dict]:
    return list(csv.DictReader(path.read_text().splitlines()))


def test_resume_after_a_kill_between_checkpoints_logs_each_update_once(tmp_path: Path) -> None:
    cfg = _cfg()
    run = tmp_path / "run"
    Trainer(cfg, run, progress=False, max_updates=2).run()  # last.pt at update 2
    shutil.copy(run / "last.pt", tmp_path / "at2.pt")
    Trainer(cfg, run, resume=True, progress=False, max_updates=3).run()  # logs update 3 and validates
    assert [r["update"] for r in _rows(run / "train.csv")] == ["1", "2", "3"]
    assert [r["update"] for r in _rows(run / "val.csv")] == ["2", "3"]  # the end of each call validates
    shutil.copy(tmp_path / "at2.pt", run / "last.pt")  # killed after update 3, before its checkpoint

    trainer = Trainer(cfg, run, resume=True, progress=False, max_updates=4)
    saved, _ = checkpoint.load(tmp_path / "at2.pt")
    assert trainer.ppo.update_count == 2 and trainer.decisions == saved["decisions"] == 2 * 2 * 4
    assert all(torch.equal(v, saved["model"][k]) for k, v in trainer.policy.state_dict().items())
    assert [r["update"] for r in _rows(run / "train.csv")] == ["1", "2"]  # update 3 is done again
    assert [r["update"] for r in _rows(run / "val.csv")] == ["2"]
    trainer.run()

    rows = _rows(run / "train.csv")
    assert [r["update"] for r in rows] == ["1", "2", "3", "4"]
    assert [int(r["decisions"]) for r in rows] == [8, 16, 24, 32]
    # the learning rate goes on along the same linear decay over 10 updates
    assert [float(r["lr"]) for r in rows] == pytest.approx([cfg.ppo.lr * (1 - u / 10) for u in range(4)])
    assert [r["update"] for r in _rows(run / "val.csv")] == ["2", "3", "4"]
    last, _ = checkpoint.load(run / "last.pt")
    assert last["update"] == 4 and last["decisions"] == 32
    # TensorBoard (as it reads the event files) shows each update once too: update 3's first
    # try is purged by the resume's restart marker, the second one stays
    events = EventAccumulator(str(run / "tb"))
    events.Reload()
    scalars = events.Scalars("train/reward")
    assert [e.step for e in scalars] == [8, 16, 24, 32]
    assert scalars[2].value == pytest.approx(float(rows[2]["reward"]))
    assert [e.step for e in events.Scalars("val/success")] == [16, 24, 32]


def test_a_resumed_run_keeps_the_columns_its_log_began_with(tmp_path: Path) -> None:
    """A run started before a column was added (stop_prob, distance_to_goal) goes on with its old
    header: the rows stay aligned with it instead of shifting."""
    cfg = _cfg()
    run = tmp_path / "run"
    Trainer(cfg, run, progress=False, max_updates=2).run()
    rows = _rows(run / "train.csv")
    old = [k for k in rows[0] if k not in ("stop_prob", "distance_to_goal")]
    with (run / "train.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=old, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    Trainer(cfg, run, resume=True, progress=False, max_updates=3).run()
    new_rows = _rows(run / "train.csv")
    assert list(new_rows[0]) == old and [r["update"] for r in new_rows] == ["1", "2", "3"]
    assert float(new_rows[2]["lr"]) == pytest.approx(cfg.ppo.lr * (1 - 2 / 10))
    assert 0.0 <= float(new_rows[2]["clip_fraction"]) <= 1.0


def test_drop_rows_after(tmp_path: Path) -> None:
    log = tmp_path / "train.csv"
    log.write_text("update,reward\n1,-3.0\n2,-2.5\n3,-2.0\n")
    assert drop_rows_after(log, 2) == 1
    assert log.read_text().splitlines() == ["update,reward", "1,-3.0", "2,-2.5"]
    assert drop_rows_after(log, 5) == 0 and drop_rows_after(tmp_path / "missing.csv", 1) == 0


def test_snapshots_keep_a_copy_of_the_checkpoint_every_keep_every_updates(tmp_path: Path) -> None:
    """train.keep_every: the copies that ship_model --checkpoint FILE chooses among after the run."""
    cfg = load_config("av_wan", "cpu", {**_overrides(), "train": {**_overrides()["train"], "keep_every": 3}})
    run = tmp_path / "run"
    Trainer(cfg, run, progress=False, max_updates=6).run()
    assert sorted(p.name for p in (run / "snapshots").iterdir()) == ["u3.pt", "u6.pt"]
    at3, _ = checkpoint.load(run / "snapshots" / "u3.pt")
    at6, _ = checkpoint.load(run / "snapshots" / "u6.pt")
    last, _ = checkpoint.load(run / "last.pt")
    assert at3["update"] == 3 and at6["update"] == last["update"] == 6
    assert all(torch.equal(v, last["model"][k]) for k, v in at6["model"].items())
    assert not all(torch.equal(v, at6["model"][k]) for k, v in at3["model"].items())  # it trained in between
    with pytest.raises(ConfigError, match="keep_every must be at least 0"):
        load_config("av_wan", "cpu", {"train": {"keep_every": -1}})


def _with(**sections) -> object:
    o = _overrides()
    for name, values in sections.items():
        o[name] = {**o.get(name, {}), **values}
    return load_config("av_wan", "cpu", o)


def test_a_resume_may_raise_the_budget_of_a_finished_run_and_nothing_else(tmp_path: Path) -> None:
    """A run that ended (or ran out of time) goes on for longer with a larger ppo.updates,
    imitation.updates or train.max_minutes; any other change, or a smaller budget, is refused."""
    run = tmp_path / "run"
    first = _with(ppo={"updates": 3}, imitation={"updates": 3})
    Trainer(first, run, progress=False).run()
    longer = _with(ppo={"updates": 5}, imitation={"updates": 5}, train={"max_minutes": 90.0})
    check_run_folder(longer, run, resume=True)
    trainer = Trainer(longer, run, resume=True, progress=False)
    assert trainer.ppo.update_count == 3
    trainer.run()
    rows = _rows(run / "train.csv")
    assert [r["update"] for r in rows] == ["1", "2", "3", "4", "5"]
    assert all(float(r["beta"]) > 0 for r in rows)  # still imitating after the resume
    # the lr decays over the new total from the resumed update on
    assert float(rows[3]["lr"]) == pytest.approx(longer.ppo.lr * max(1 - 3 / 5, longer.ppo.lr_floor))
    with pytest.raises(checkpoint.CheckpointError, match=r"may raise ppo.updates, not lower it \(5 -> 4\)"):
        check_run_folder(_with(ppo={"updates": 4}, imitation={"updates": 4}, train={"max_minutes": 90.0}), run, True)
    with pytest.raises(checkpoint.CheckpointError, match=r"ppo.lr was .*only ppo.updates, imitation.updates"):
        check_run_folder(
            _with(ppo={"updates": 5, "lr": 1e-3}, imitation={"updates": 5}, train={"max_minutes": 90.0}), run, True
        )
    # how often copies are kept is not the recipe: a run started without snapshots keeps them from here
    kept = _with(ppo={"updates": 6}, imitation={"updates": 6}, train={"max_minutes": 90.0, "keep_every": 3})
    check_run_folder(kept, run, resume=True)
    Trainer(kept, run, resume=True, progress=False).run()
    assert sorted(p.name for p in (run / "snapshots").iterdir()) == ["u6.pt"]
    ppo_run = tmp_path / "ppo"
    Trainer(_with(ppo={"updates": 3}, imitation={"updates": 1}), ppo_run, progress=False).run()
    with pytest.raises(checkpoint.CheckpointError, match="stopped imitating at update 1"):
        check_run_folder(_with(ppo={"updates": 4}, imitation={"updates": 4}), ppo_run, True)
