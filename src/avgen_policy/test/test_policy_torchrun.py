"""Scale-out: ``train`` under torchrun (two "nodes" on this machine) gives the same run as
``--nproc 2``; a rank that dies stops the others with a clear message; ``train.device`` says in
one line when the machine lacks the device. CUDA tests skip without a GPU."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from avgen_policy import checkpoint
from avgen_policy.devices import DeviceError, backend_for, resolve_device

TORCHRUN = [sys.executable, "-m", "torch.distributed.run"]
TRAIN = [sys.executable, "-m", "avgen_policy.tools.train"]
# A small av_wan run: 2 envs x 4 decisions per process and update, a tiny network, 2 updates.
SMALL = [
    "--config",
    "av_wan",
    "--set",
    "ppo.num_envs=2",
    "ppo.num_steps=4",
    "ppo.minibatches=1",
    "model.hidden=32",
    "imitation.updates=0",
    "train.val_every=1000000",
    "train.val_episodes=2",
    "train.checkpoint_every=1",
    "train.threads=1",
]
no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="checks the failure on a machine without CUDA")
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR")}
    env["OMP_NUM_THREADS"] = "1"
    return env


def _node(rank: int, port: int, out: Path, *extra: str) -> subprocess.Popen:
    """One torchrun "node" of a two-node run on this machine (static rendezvous on 127.0.0.1)."""
    cmd = [
        *TORCHRUN,
        "--nnodes",
        "2",
        "--nproc-per-node",
        "1",
        "--node-rank",
        str(rank),
        "--master-addr",
        "127.0.0.1",
        "--master-port",
        str(port),
        "-m",
        "avgen_policy.tools.train",
        *SMALL,
        "--out",
        str(out),
        *extra,
    ]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())


def _weights(path: Path) -> dict[str, torch.Tensor]:
    data, _ = checkpoint.load(path)
    return data["model"]


def test_two_torchrun_nodes_train_as_nproc_2(tmp_path: Path) -> None:
    """The same processes, seeds and data either way: the same weights after 2 updates, the same
    logs, and a run folder that --nproc 2 would resume (its world size is train.nproc)."""
    spawned = subprocess.run(
        [*TRAIN, *SMALL, "--nproc", "2", "--max-updates", "2", "--out", str(tmp_path / "spawn")],
        capture_output=True,
        text=True,
        timeout=600,
        env=_env(),
    )
    assert spawned.returncode == 0, spawned.stderr[-3000:]
    port = _port()
    nodes = [_node(r, port, tmp_path / "torchrun", "--max-updates", "2") for r in (0, 1)]
    outs = [n.communicate(timeout=600) for n in nodes]
    for n, (_, err) in zip(nodes, outs, strict=True):
        assert n.returncode == 0, err[-3000:]
    a, b = _weights(tmp_path / "spawn" / "last.pt"), _weights(tmp_path / "torchrun" / "last.pt")
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-5, atol=1e-6, msg=k)
    _, cfg = checkpoint.load(tmp_path / "torchrun" / "last.pt")
    assert cfg.train.nproc == 2
    rows = (tmp_path / "torchrun" / "train.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0] == (tmp_path / "spawn" / "train.csv").read_text().splitlines()[0]
    assert (tmp_path / "torchrun" / "command.txt").read_text().startswith("torchrun ")
    assert '"out"' in outs[0][0] and '"out"' not in outs[1][0]  # rank 0 alone prints the summary
    # --resume under torchrun continues the run: one more update, logged once
    port = _port()
    nodes = [_node(r, port, tmp_path / "torchrun", "--resume", "--max-updates", "3") for r in (0, 1)]
    for n in nodes:
        _, err = n.communicate(timeout=600)
        assert n.returncode == 0, err[-3000:]
    rows = (tmp_path / "torchrun" / "train.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2", "3"]
    assert checkpoint.load(tmp_path / "torchrun" / "last.pt")[0]["update"] == 3


def test_ranks_that_disagree_on_the_config_are_named(tmp_path: Path) -> None:
    port = _port()
    nodes = [_node(0, port, tmp_path / "o"), _node(1, port, tmp_path / "o", "--set", "ppo.lr=1e-3")]
    errs = [n.communicate(timeout=300)[1] for n in nodes]
    assert all(n.returncode != 0 for n in nodes)
    assert "rank 1 of 2 runs another training than rank 0 (ppo.lr differs)" in errs[0], errs[0][-3000:]
    assert "start every rank with the same command" in errs[1], errs[1][-3000:]
    assert not (tmp_path / "o" / "train.csv").exists()


def test_a_killed_rank_stops_the_other_with_a_clear_message(tmp_path: Path) -> None:
    port = _port()
    out = tmp_path / "run"
    nodes = [_node(r, port, out, "--set", "ppo.updates=100000") for r in (0, 1)]
    try:
        deadline = time.monotonic() + 300
        # an update logged and checkpointed (the row is written just before the checkpoint: killed in
        # between, there would be no last.pt to keep)
        while not (out / "last.pt").exists() or len((out / "train.csv").read_text().splitlines()) < 2:
            assert time.monotonic() < deadline, "the run never checkpointed an update"
            assert all(n.poll() is None for n in nodes), [n.communicate()[1][-2000:] for n in nodes]
            time.sleep(0.2)
        worker = _child_of(nodes[1].pid)
        os.kill(worker, signal.SIGKILL)
        _, err = nodes[0].communicate(timeout=COLLECTIVE_WAIT_S)
    finally:
        for n in nodes:
            if n.poll() is None:
                n.kill()
                n.communicate()
    assert nodes[0].returncode != 0
    assert "rank 0 of 2 lost the process group" in err and "--resume" in err, err[-3000:]
    assert (out / "last.pt").exists()  # what was checkpointed before the kill stays


COLLECTIVE_WAIT_S = 240  # the survivor notices the dead peer at its next collective (seconds here)


def _child_of(pid: int) -> int:
    """The training process torchrun's agent ``pid`` started."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        if children:
            return int(children[0])
        time.sleep(0.1)
    raise AssertionError(f"torchrun agent {pid} started no worker")


def test_torchrun_and_nproc_together_is_a_clear_error(tmp_path: Path) -> None:
    env = {**_env(), "RANK": "0", "WORLD_SIZE": "1", "LOCAL_RANK": "0", "MASTER_ADDR": "127.0.0.1"}
    env["MASTER_PORT"] = str(_port())
    r = subprocess.run(
        [*TRAIN, *SMALL, "--nproc", "2", "--out", str(tmp_path / "o")], capture_output=True, text=True, env=env
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "under torchrun give --nproc-per-node to torchrun" in r.stderr
    env.pop("MASTER_PORT")
    r = subprocess.run([*TRAIN, *SMALL, "--out", str(tmp_path / "o")], capture_output=True, text=True, env=env)
    assert r.returncode == 1 and "MASTER_PORT not set" in r.stderr and "Traceback" not in r.stderr


@no_cuda
def test_cuda_on_a_machine_without_it_is_one_line(tmp_path: Path) -> None:
    r = subprocess.run(
        [*TRAIN, "--config", "av_gen", "--preset", "paper", "--set", "train.device=cuda", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
        env=_env(),
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no CUDA device" in lines[0] and "use device auto or cpu" in lines[0], r.stderr
    assert not (tmp_path / "o").exists()  # refused before anything was written
    r = subprocess.run(
        [sys.executable, "-m", "avgen_policy.tools.evaluate", "--checkpoint", "av_gen", "--device", "cuda"],
        capture_output=True,
        text=True,
        timeout=120,
        env=_env(),
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr and "no CUDA device" in r.stderr, r.stderr


@no_cuda
def test_auto_is_the_cpu_here_and_bad_specs_are_refused() -> None:
    assert resolve_device("auto") == torch.device("cpu") and resolve_device("cpu") == torch.device("cpu")
    assert backend_for(resolve_device("auto")) == "gloo"
    for bad in ("gpu", "cuda:x", "CUDA", ""):
        with pytest.raises(DeviceError, match="auto, cpu, cuda or cuda:N"):
            resolve_device(bad)
    with pytest.raises(DeviceError, match="no CUDA device"):
        resolve_device("cuda:0")


@needs_cuda
def test_cuda_device_trains_and_evaluates(tmp_path: Path) -> None:
    r = subprocess.run(
        [*TRAIN, *SMALL, "--set", "train.device=cuda", "--max-updates", "2", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=600,
        env=_env(),
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert backend_for(resolve_device("cuda")) == "nccl"
    assert all(v.device.type == "cpu" for v in _weights(tmp_path / "o" / "last.pt").values())  # loads anywhere
