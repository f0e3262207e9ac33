"""Checkpoint and log writes under faults: a full disk while writing is one clear error that keeps
the previous checkpoint, and what a kill leaves (a torn CSV row, a torn header, temporary files)
is repaired by the resume instead of being read or piling up."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
import torch

from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config
from avgen_policy.trainer import drop_rows_after, remove_temporary_files


def _payload() -> dict:
    cfg = load_config("av_wan", "cpu", {"model": {"hidden": 16}})
    torch.manual_seed(0)
    return {**checkpoint.model_payload(build_policy(cfg), cfg), "update": 2}


def _full_disk_after(nbytes: int):
    """A torch.save that gets ``nbytes`` onto the disk, then finds it full (as write(2) does)."""

    def save(obj, f, *args, **kwargs) -> None:
        f.write(b"\0" * nbytes)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    return save


def test_a_full_disk_keeps_the_previous_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "run" / "last.pt"
    checkpoint.save(path, _payload())
    before = path.read_bytes()
    old, _ = checkpoint.load(path)
    newer = {**_payload(), "update": 4}
    monkeypatch.setattr(torch, "save", _full_disk_after(4096))
    with pytest.raises(checkpoint.CheckpointError) as err:
        checkpoint.save(path, newer)
    assert str(err.value) == f"cannot write checkpoint {path}: No space left on device; the previous checkpoint is kept"
    assert "\n" not in str(err.value)
    monkeypatch.undo()
    assert path.read_bytes() == before  # byte for byte, and it still loads with the same weights
    again, _ = checkpoint.load(path)
    assert again["update"] == 2 and all(torch.equal(v, old["model"][k]) for k, v in again["model"].items())
    assert sorted(p.name for p in path.parent.iterdir()) == ["last.pt"]  # no temporary file left


def test_a_failing_fsync_or_a_first_write_fails_the_same_way(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The data can also be refused when it is flushed (fsync: EIO, EDQUOT); with no previous file
    the message says nothing is kept."""
    path = tmp_path / "best.pt"

    def fsync(fd: int) -> None:
        raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))

    monkeypatch.setattr(os, "fsync", fsync)
    with pytest.raises(checkpoint.CheckpointError, match=r"^cannot write checkpoint .*best\.pt: Disk quota exceeded$"):
        checkpoint.save(path, _payload())
    assert list(tmp_path.iterdir()) == []


def test_the_trainer_stops_loudly_on_a_full_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A run whose disk fills stops with the error (no silent skipping of checkpoints) and the
    checkpoint of the update before is the one a --resume finds."""
    from avgen_policy.trainer import Trainer

    cfg = load_config(
        "av_wan",
        "cpu",
        {
            "env": {"num_scenes": 2, "max_steps": 40},
            "ppo": {"num_envs": 2, "num_steps": 4, "minibatches": 1, "updates": 4},
            "model": {"hidden": 16},
            "train": {"val_every": 100, "val_episodes": 2, "checkpoint_every": 1, "nproc": 1},
        },
    )
    trainer = Trainer(cfg, tmp_path, progress=False, max_updates=1)
    trainer.run()
    real = torch.save
    monkeypatch.setattr(torch, "save", _full_disk_after(100))
    trainer.max_updates = 2
    with pytest.raises(checkpoint.CheckpointError, match="No space left on device; the previous checkpoint is kept"):
        trainer.run()
    monkeypatch.setattr(torch, "save", real)
    data, _ = checkpoint.load(tmp_path / "last.pt")
    assert data["update"] == 1
    assert not list(tmp_path.glob("*.tmp"))


def test_a_torn_last_row_is_dropped(tmp_path: Path) -> None:
    """A kill in the middle of an append leaves a row without its line end (here update 12 torn
    to "1", which must not pass for update 1) or with too few fields."""
    log = tmp_path / "train.csv"
    log.write_text("update,reward\r\n1,-3.0\r\n2,-2.5\r\n1")
    assert drop_rows_after(log, 2) == 1
    assert log.read_bytes() == b"update,reward\r\n1,-3.0\r\n2,-2.5\r\n"
    log.write_text("update,reward\r\n1,-3.0\r\n2\r\n")
    assert drop_rows_after(log, 2) == 1
    assert log.read_text().splitlines() == ["update,reward", "1,-3.0"]


def test_a_torn_header_removes_the_log(tmp_path: Path) -> None:
    """Killed while the first row's header was written: the next row starts the file again."""
    log = tmp_path / "val.csv"
    log.write_text("upd")
    assert drop_rows_after(log, 2) == 0
    assert not log.exists()


def test_temporary_files_of_killed_writes_are_removed(tmp_path: Path) -> None:
    checkpoint.save(tmp_path / "last.pt", _payload())
    complete = (tmp_path / "last.pt").read_bytes()
    (tmp_path / "last.ptq1w2e3.tmp").write_bytes(complete[: len(complete) // 2])  # killed mid-write
    (tmp_path / "best.ptabc.tmp").write_bytes(b"")
    (tmp_path / "train.csv.tmp").write_text("update\n1\n")
    (tmp_path / "notes.tmp").write_text("a user's file")  # not ours: kept
    gone = remove_temporary_files(tmp_path)
    assert sorted(p.name for p in gone) == ["best.ptabc.tmp", "last.ptq1w2e3.tmp", "train.csv.tmp"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt", "notes.tmp"]
    assert checkpoint.load(tmp_path / "last.pt")[0]["update"] == 2
