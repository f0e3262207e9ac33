"""Data-parallel PPO: two processes (gloo, CPU) give the same update as one process on the same data,
and train.csv hears of the episodes of both."""

from __future__ import annotations

import socket

import numpy as np
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from avgen_policy.config import ModelConfig, PPOConfig
from avgen_policy.networks import AVWaN
from avgen_policy.ppo import PPO, Rollout
from avgen_policy.trainer import gather_episodes

SMALL = ModelConfig(hidden=16, map_size=48, audio_channels=(4, 4, 4))
T, E = 5, 4


def make_rollout(envs: slice) -> Rollout:
    rng = np.random.default_rng(0)
    obs = {
        "spectrogram": rng.random((T + 1, E, 65, 26, 2), dtype=np.float32),
        "occupancy": rng.random((T + 1, E, 2, 48, 48), dtype=np.float32),
        "acoustic": rng.random((T + 1, E, 20, 20), dtype=np.float32) * 1e-3,
        "navigable": rng.random((T + 1, E, 81)) < 0.7,
    }
    obs["navigable"][..., 40] = True
    actions = np.array([[rng.choice(np.nonzero(obs["navigable"][t, e])[0]) for e in range(E)] for t in range(T)])
    n = envs.stop - envs.start
    r = Rollout(T, n, SMALL.hidden)
    r.obs = {k: v[:, envs].copy() for k, v in obs.items()}
    r.actions = actions[:, envs].copy()
    r.log_probs = np.log(rng.uniform(0.005, 0.05, (T, E)).astype(np.float32))[:, envs].copy()
    r.values = rng.standard_normal((T + 1, E)).astype(np.float32)[:, envs].copy()
    r.rewards = rng.standard_normal((T, E)).astype(np.float32)[:, envs].copy()
    r.dones = (rng.random((T, E)) < 0.2).astype(np.float32)[:, envs].copy()
    r.masks = np.ones((T + 1, E), dtype=np.float32)[:, envs].copy()
    r.masks[1:] = 1.0 - r.dones
    r.state0 = torch.zeros(1, n, SMALL.hidden)
    r.t = T
    return r


def updated_parameters(envs: slice) -> list[torch.Tensor]:
    torch.manual_seed(0)
    policy = AVWaN(SMALL)
    ppo = PPO(policy, PPOConfig(num_envs=envs.stop - envs.start, num_steps=T, epochs=3, updates=10), seed=0)
    ppo.update(make_rollout(envs))
    return [p.detach().clone() for p in policy.parameters()]


def _worker(rank: int, world: int, port: int, queue) -> None:
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world)
    try:
        per = E // world
        params = updated_parameters(slice(rank * per, (rank + 1) * per))
        # rank 0 ended two episodes in the update, rank 1 one (or none, in a second update)
        ended = [{"reward": 1.0, "success": 1.0}, {"reward": -2.0, "success": 0.0}] if rank == 0 else [{"reward": 5.0}]
        gathered = [gather_episodes(ended, world), gather_episodes(ended if rank == 0 else [], world)]
        queue.put((rank, [p.numpy() for p in params] if rank == 0 else None, gathered))
        dist.barrier()  # neither process tears the group down while the other still uses it
    finally:
        dist.destroy_process_group()


def test_two_processes_match_one_process():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as each worker: the same kernels on both sides, whatever the machine picks
    try:
        single = updated_parameters(slice(0, E))
    finally:
        torch.set_num_threads(threads)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ctx = mp.get_context("spawn")
    queue = ctx.SimpleQueue()
    procs = mp.start_processes(_worker, args=(2, port, queue), nprocs=2, join=False, start_method="spawn")
    results = dict((r, (params, gathered)) for r, params, gathered in (queue.get(), queue.get()))
    while not procs.join(timeout=60):  # joined after reading: a child blocks until its result is read
        pass
    double = results[0][0]
    # train.csv's episode metrics: every process's episodes, in rank order, the same on both
    ended0 = [{"reward": 1.0, "success": 1.0}, {"reward": -2.0, "success": 0.0}]
    for rank in (0, 1):
        assert results[rank][1] == [[*ended0, {"reward": 5.0}], ended0]
    torch.manual_seed(0)
    initial = [p.detach() for p in AVWaN(SMALL).parameters()]
    assert any(not torch.allclose(a, b) for a, b in zip(single, initial, strict=True))  # the update did something
    for a, b in zip(single, double, strict=True):
        assert np.allclose(a.numpy(), b, atol=1e-5), np.abs(a.numpy() - b).max()
