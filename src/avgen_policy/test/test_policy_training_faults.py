"""Training under SIGKILL: ``ros2 run avgen_policy train`` killed at seeded random points and
continued with ``--resume`` ends where an uninterrupted run of the same seed ends.

Each kill waits for a new checkpoint, then a seeded random fraction of a checkpoint interval (so
it lands in a rollout, an update, a validation, a CSV append or a checkpoint write), SIGKILLs the
training process (with DD-PPO: the ``train`` process that spawned the workers, or one worker)
and checks that every process of the run is gone before resuming. One kill is placed inside a
checkpoint write on purpose: torch.save writes half the file, then the process kills itself.

What is compared with the uninterrupted run, and why not everything exactly: a resume restores
the weights, the optimiser, every RNG (each process's) and the counters, but the environments
start fresh episodes (the episodes in progress, the GRU states and DAgger's replay are not in
the checkpoint). So the runs are bit-identical up to the first checkpoint a resume started from
(asserted: every train.csv / val.csv column but the wall-clock ones), and the schedule stays
exact to the end (update, decisions, lr, beta, the val.csv updates, the last checkpoint's
counters). After that the trajectories differ, and the final weights are held to what diverging
data can do: from the same weights, Adam moves a parameter by at most ``ADAM_STEP * lr`` per
step, so two runs that part at step k differ by at most ``2 * ADAM_STEP * max lr * (steps - k)``.
The summary line reports the largest parameter difference seen.
"""

from __future__ import annotations

import csv
import io
import math
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import torch

WAIT_S = 600  # bound of every wait: a hang fails the test instead of stalling the suite
POLL_S = 0.05
WALL_CLOCK = {"elapsed_s", "decisions_per_s"}  # the only columns that may differ before the runs part
SCHEDULE = ("update", "decisions", "lr", "beta")
EVERY = 2  # checkpoint_every: a kill between two checkpoints loses logged rows the resume must drop


def _sets(updates: int, nproc: int) -> list[str]:
    return [
        "env.num_scenes=2",
        "env.max_steps=40",
        "ppo.num_envs=2",
        "ppo.num_steps=4",
        "ppo.minibatches=1",
        f"ppo.updates={updates}",
        "model.hidden=16",
        "train.val_every=3",
        "train.val_episodes=2",
        f"train.checkpoint_every={EVERY}",
        f"train.nproc={nproc}",
        "train.seed=5",
    ]


def _args(out: Path, updates: int, nproc: int, resume: bool) -> list[str]:
    return ["--config", "av_wan", "--out", str(out), "--set", *_sets(updates, nproc)] + (["--resume"] if resume else [])


ROS2_RUN = ["ros2", "run", "avgen_policy", "train"]

# The training tool with torch.save replaced: the AT-th save writes half its bytes into the
# temporary file and the process SIGKILLs itself (MODE torn), or the disk is full (MODE full).
FAULTY_SAVE = """
import io, os, signal, sys, errno, torch
from avgen_policy.tools import train
at, mode, calls, real = int(os.environ["FAULT_AT"]), os.environ["FAULT_MODE"], [0], torch.save
def save(obj, f, *args, **kwargs):
    calls[0] += 1
    if calls[0] < at:
        return real(obj, f, *args, **kwargs)
    if mode == "full":
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    buf = io.BytesIO()
    real(obj, buf, *args, **kwargs)
    f.write(buf.getvalue()[: len(buf.getvalue()) // 2])
    f.flush()
    os.kill(os.getpid(), signal.SIGKILL)
torch.save = save
sys.argv[0] = "train"
raise SystemExit(train.main(sys.argv[1:]))
"""


# -- processes, through /proc (no psutil here) -------------------------------------------------------
def _table() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, state letter) of every process."""
    out = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                stat = Path(f"/proc/{name}/stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2 :].split()
            out[int(name)] = (int(fields[1]), fields[0])
    return out


def _descendants(pid: int) -> list[int]:
    table, found, todo = _table(), [], [pid]
    while todo:
        parent = todo.pop()
        kids = sorted(p for p, (pp, _) in table.items() if pp == parent)
        found += kids
        todo += kids
    return found


def _alive(pids: list[int]) -> list[int]:
    table = _table()
    return [p for p in pids if p in table and table[p][1] not in "ZX"]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _wait_gone(pids: list[int], what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while _alive(pids):
        if time.monotonic() > deadline:
            left = {p: _cmdline(p) for p in _alive(pids)}
            for p in left:
                os.kill(p, signal.SIGKILL)
            pytest.fail(f"{what}: processes outlived the killed training: {left}")
        time.sleep(POLL_S)


# -- the runs ------------------------------------------------------------------------------------
def _rows(path: Path) -> list[dict]:
    return list(csv.DictReader(io.StringIO(path.read_text())))


def _load(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


def _checkpoint_update(out: Path, seen: tuple | None) -> tuple[int | None, tuple | None]:
    """last.pt's update when the file changed since ``seen`` (its inode and mtime), else None."""
    try:
        st = (out / "last.pt").stat()
    except FileNotFoundError:
        return None, seen
    key = (st.st_ino, st.st_mtime_ns)
    if key == seen:
        return None, seen
    return int(_load(out / "last.pt")["update"]), key  # renamed into place whole: never a torn read


def _last_logged(out: Path) -> int:
    """The last update train.csv holds a whole row of (0 before the first)."""
    try:
        rows = _rows(out / "train.csv")
    except FileNotFoundError:
        return 0
    return max((int(r["update"]) for r in rows if r.get("update", "").isdigit()), default=0)


def uninterrupted(out: Path, updates: int, nproc: int) -> None:
    """The reference run."""
    r = subprocess.run([*ROS2_RUN, *_args(out, updates, nproc, False)], capture_output=True, text=True, timeout=WAIT_S)
    assert r.returncode == 0, r.stderr[-3000:]


@dataclass
class Kills:
    kills: int = 0
    resumed_from: list[int] = field(default_factory=list)  # the checkpoint update each resume began at
    first: Path | None = None  # a copy of the checkpoint the first resume began from
    victims: list[str] = field(default_factory=list)


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    with log.open("a") as err:
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)


def _trainer_of(proc: subprocess.Popen) -> int:
    """The training process under ``ros2 run`` (its child)."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline and proc.poll() is None:
        kids = _descendants(proc.pid)
        if kids:
            return kids[0]
        time.sleep(POLL_S)
    pytest.fail(f"no training process under ros2 run (exit {proc.poll()})")


def _workers(trainer: int, nproc: int) -> list[int]:
    """The DD-PPO processes spawned by ``trainer`` (rank order is pid order), once all are up."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        found = [p for p in _descendants(trainer) if "spawn_main" in _cmdline(p)]
        if len(found) == nproc:
            return found
        time.sleep(POLL_S)
    pytest.fail(f"the {nproc} DD-PPO processes of {trainer} did not appear")


def _record_resume(out: Path, kills: Kills, scratch: Path) -> None:
    update = int(_load(out / "last.pt")["update"])
    kills.resumed_from.append(update)
    if kills.first is None:
        kills.first = scratch / "first_resume.pt"
        shutil.copy(out / "last.pt", kills.first)


def with_kills(
    out: Path,
    updates: int,
    nproc: int,
    kills: int,
    seed: int,
    scratch: Path,
    start: Kills | None = None,
) -> Kills:
    """Run to the end, SIGKILLing ``kills`` times: each after a new checkpoint, at once or once a
    seeded number of rows past it are logged. With ``start`` the run exists already (resumed first)."""
    rng = random.Random(seed)
    done = start or Kills()
    log = scratch / "stderr.txt"
    resume = start is not None
    while True:
        if resume:
            _record_resume(out, done, scratch)
        proc = _start([*ROS2_RUN, *_args(out, updates, nproc, resume)], log)
        resume = True
        try:
            if done.kills >= kills:
                assert proc.wait(timeout=WAIT_S) == 0, log.read_text()[-3000:]
                return done
            trainer = _trainer_of(proc)
            workers = _workers(trainer, nproc) if nproc > 1 else []
            begun = int(_load(out / "last.pt")["update"]) if (out / "last.pt").exists() else 0
            target = begun + EVERY
            assert target <= updates - 2 * EVERY, "too few updates left for another kill to land"
            seen, update = None, None
            deadline = time.monotonic() + WAIT_S
            while update is None or update < target:
                assert proc.poll() is None, f"the training ended (exit {proc.returncode}): {log.read_text()[-3000:]}"
                assert time.monotonic() < deadline, f"no checkpoint of update {target}"
                time.sleep(POLL_S)
                new, seen = _checkpoint_update(out, seen)
                update = new if new is not None else update
            # A seeded point of progress, not of wall time (a machine busier in the reference run
            # than in this one made a timed offset overshoot the end of the run): right after the
            # checkpoint, or once rows past it are logged, which the resume must then drop.
            past = target + rng.randrange(EVERY)
            while _last_logged(out) < past:
                assert proc.poll() is None, f"the training ended (exit {proc.returncode}): {log.read_text()[-3000:]}"
                assert time.monotonic() < deadline, f"no row of update {past}"
                time.sleep(POLL_S)
            victim = "train" if nproc == 1 or done.kills == 0 else rng.choice(["train", "train", "rank 0", "rank 1"])
            pid = trainer if victim == "train" else workers[int(victim[-1])]
            tree = [trainer, *_descendants(trainer)]
            assert proc.poll() is None, "the training ended before its kill"
            os.kill(pid, signal.SIGKILL)
            done.kills += 1
            done.victims.append(victim)
            proc.wait(timeout=WAIT_S)
            _wait_gone(tree, f"kill {done.kills} ({victim})")
        finally:
            if proc.poll() is None:  # a failed assertion: leave nothing running
                for p in _alive([proc.pid, *_descendants(proc.pid)]):
                    os.kill(p, signal.SIGKILL)
                proc.wait(timeout=WAIT_S)


def faulty_save(out: Path, updates: int, at: int, mode: str) -> subprocess.CompletedProcess:
    """The training tool (as ``ros2 run`` starts it) with the ``at``-th torch.save faulty."""
    env = {**os.environ, "FAULT_AT": str(at), "FAULT_MODE": mode}
    cmd = [sys.executable, "-c", FAULTY_SAVE, *_args(out, updates, 1, False)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=WAIT_S, env=env)


# -- the comparison ------------------------------------------------------------------------------------
def adam_step_bound(beta1: float, beta2: float, steps: int) -> float:
    """The most one Adam step moves a parameter, in units of lr, over the first ``steps`` steps:
    |m^_t| / sqrt(v^_t) <= sqrt(1 - b2^t) / (1 - b1^t) * (1 - b1) / sqrt(1 - b2) * sum_i (b1 / sqrt(b2))^i
    (each past gradient bounds v from below; eps only makes the step smaller)."""
    r = beta1 / math.sqrt(beta2)
    return max(
        math.sqrt(1 - beta2**t) / (1 - beta1**t) * (1 - beta1) / math.sqrt(1 - beta2) * (1 - r**t) / (1 - r)
        for t in range(1, steps + 1)
    )


def _adam_steps(ckpt: dict) -> int:
    return max(int(s["step"]) for s in ckpt["optimizer"]["state"].values())


def compare(ref: Path, run: Path, kills: Kills, updates: int) -> tuple[float, float]:
    """Assert what must match (see the module docstring); returns the largest parameter difference
    and its bound."""
    a, b = _rows(ref / "train.csv"), _rows(run / "train.csv")
    assert [r["update"] for r in b] == [str(u) for u in range(1, updates + 1)]  # each update logged once
    for col in SCHEDULE:
        assert [r[col] for r in b] == [r[col] for r in a], col
    parted = kills.resumed_from[0]  # identical runs up to here
    assert parted >= 1
    for ra, rb in zip(a[:parted], b[:parted], strict=True):
        assert {k: v for k, v in ra.items() if k not in WALL_CLOCK} == {
            k: v for k, v in rb.items() if k not in WALL_CLOCK
        }
    va, vb = _rows(ref / "val.csv"), _rows(run / "val.csv")
    assert [r["update"] for r in vb] == [r["update"] for r in va]
    early = [r for r in va if int(r["update"]) <= parted]
    assert [{k: v for k, v in r.items() if k != "elapsed_s"} for r in vb[: len(early)]] == [
        {k: v for k, v in r.items() if k != "elapsed_s"} for r in early
    ]
    last_a, last_b, first = _load(ref / "last.pt"), _load(run / "last.pt"), _load(kills.first)
    assert (
        (last_b["update"], last_b["decisions"])
        == (last_a["update"], last_a["decisions"])
        == (updates, last_a["decisions"])
    )
    assert not list(run.glob("*.tmp")), "temporary files left"
    if last_b.get("ranks_rng") is not None:  # DD-PPO: each process resumes its own streams, not process 0's
        states = [r["sampler_rng"]["state"] for r in last_b["ranks_rng"]]
        assert len(states) == 2 and states[0] != states[1]
    delta = max(float((last_b["model"][k].float() - v.float()).abs().max()) for k, v in last_a["model"].items())
    steps = _adam_steps(last_a) - _adam_steps(first)
    beta1, beta2 = last_a["optimizer"]["param_groups"][0]["betas"]
    lr = max(float(r["lr"]) for r in a[parted - 1 :])
    bound = 2 * adam_step_bound(beta1, beta2, _adam_steps(last_a)) * lr * steps
    assert math.isfinite(delta) and delta <= bound, (delta, bound)
    print(
        f"{run.name}: parted at update {parted}, resumed from {kills.resumed_from}, max |weight difference|"
        f" {delta:.3g} <= bound {bound:.3g} ({steps} Adam steps after parting, lr <= {lr:.3g}), killed {kills.victims}"
    )
    return delta, bound


# -- the tests -----------------------------------------------------------------------------------------
def _summary(record_property, kills: int, delta: float) -> None:
    """The summary line: printed, and handed to the terminal summary (``fault summary``)."""
    line = f"training kills: {kills} resume max delta: {delta:.3g}"
    print(line)
    record_property("fault summary", line)


def test_kills_mid_checkpoint_and_mid_run_resume_to_the_uninterrupted_run(tmp_path: Path, record_property) -> None:
    """The quick variant (in ``make test``): a kill inside a checkpoint write, then one at a seeded
    random point; the resumed run ends on the uninterrupted run's schedule and near its weights."""
    updates = 8
    uninterrupted(tmp_path / "ref", updates, 1)
    run = tmp_path / "run"
    r = faulty_save(run, updates, at=3, mode="torn")  # saves: last.pt@2, best.pt@3, last.pt@4 (torn)
    assert r.returncode == -signal.SIGKILL, r.stderr[-3000:]
    torn = list(run.glob("last.pt*.tmp"))
    assert len(torn) == 1 and torn[0].stat().st_size > 0
    assert int(_load(run / "last.pt")["update"]) == 2  # the complete checkpoint before the torn one
    kills = with_kills(run, updates, 1, 2, seed=0, scratch=tmp_path, start=Kills(kills=1))
    delta, _ = compare(tmp_path / "ref", run, kills, updates)
    assert kills.resumed_from[0] == 2
    _summary(record_property, kills.kills, delta)


@pytest.mark.faults
def test_ten_kills_across_one_and_two_process_runs(tmp_path: Path, record_property) -> None:
    """The full variant (``make test-faults``): 7 kills of a one-process run (the first inside a
    checkpoint write) and 4 of a DD-PPO run with 2 processes (the first of the ``train`` process
    that spawned them, then seeded picks of it or one worker), each resumed; no process of a
    killed run survives it, and each run ends as its uninterrupted twin (see the module)."""
    deltas, total = [], 0
    for nproc, updates, kills in ((1, 28, 7), (2, 20, 4)):  # room for kills that land late
        ref, run = tmp_path / f"ref{nproc}", tmp_path / f"run{nproc}"
        uninterrupted(ref, updates, nproc)
        start = None
        if nproc == 1:
            r = faulty_save(run, updates, at=3, mode="torn")
            assert r.returncode == -signal.SIGKILL, r.stderr[-3000:]
            start = Kills(kills=1)
        done = with_kills(run, updates, nproc, kills, seed=nproc, scratch=tmp_path, start=start)
        assert done.kills == kills and (nproc == 1 or done.victims[0] == "train")
        deltas.append(compare(ref, run, done, updates)[0])
        total += done.kills
    assert total >= 10
    _summary(record_property, total, max(deltas))


@pytest.mark.faults
def test_a_full_disk_stops_the_training_tool_with_one_line(tmp_path: Path) -> None:
    """The third torch.save (last.pt at update 4) finds the disk full: exit 1, one line naming the
    file, no traceback, last.pt of update 2 kept, and --resume goes on from it."""
    run = tmp_path / "run"
    r = faulty_save(run, 6, at=3, mode="full")
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        f"train: error: cannot write checkpoint {run / 'last.pt'}: No space left on device;"
        " the previous checkpoint is kept"
    )
    assert int(_load(run / "last.pt")["update"]) == 2 and not list(run.glob("*.tmp"))
    r = subprocess.run([*ROS2_RUN, *_args(run, 6, 1, True)], capture_output=True, text=True, timeout=WAIT_S)
    assert r.returncode == 0, r.stderr[-3000:]
    assert [row["update"] for row in _rows(run / "train.csv")] == [str(u) for u in range(1, 7)]


def _file_size_limit(limit: int):
    """preexec_fn: files larger than ``limit`` bytes cannot be written (EFBIG, the signal ignored),
    for this process and the DD-PPO processes it spawns: a full disk that reaches every rank."""

    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.faults
def test_a_write_error_in_a_ddppo_process_is_one_line_and_ends_every_process(tmp_path: Path) -> None:
    """With --nproc 2 the checkpoint is written in a spawned process: its write error reaches the
    user as the one line of a one-process run, not as torch.multiprocessing's traceback, and no
    process is left training or waiting in a collective."""
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [*ROS2_RUN, *_args(run, 6, 2, False)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_file_size_limit(1_000_000),  # train.csv fits; a checkpoint (about 2 MB) does not
    )
    _, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 1 and "Traceback" not in stderr, stderr[-3000:]
    assert stderr.strip().splitlines()[-1] == f"train: error: cannot write checkpoint {run / 'last.pt'}: File too large"
    assert not list(run.glob("*.tmp")) and not (run / "last.pt").exists()
    assert _alive(_descendants(proc.pid)) == []
