"""Measure training throughput (rollout + PPO updates, end to end) of the cpu presets; JSON out.

``decisions_per_second`` counts policy decisions: waypoints for AV-WaN / AV-GeN, low-level
actions for AV-NAV, over rollouts and PPO updates (validation, which a training run adds every
``val_every`` updates, is not timed). Before timing, every training scene is generated (a run
does that once, in its first minutes) and ``--warmup`` updates are run. ``--nproc N`` times N
data-parallel processes as ``train --nproc N`` runs them (DD-PPO over torch.distributed, one
gradient all-reduce per minibatch) and reports the decisions of all of them per second of wall
time. The default is the presets' own ``train.nproc`` (2 for the cpu presets: what one training
run on this 2-core machine gets); ``--nproc 1`` gives the figure of one process on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from avgen_policy.config import load_config
from avgen_policy.trainer import Trainer
from avgen_sim.cli import tool
from avgen_sim.config import ConfigError
from avgen_sim.episodes import scene_ids


def _measure(name: str, preset: str, warmup: int, updates: int, rank: int = 0, world: int = 1) -> dict:
    import torch.distributed as dist

    cfg = load_config(name, preset, {"train": {"val_every": 10**9, "checkpoint_every": 10**9}})
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, tmp, progress=False, max_updates=warmup, rank=rank, world=world)
        trainer.validate_at_end = False  # rollouts and PPO updates only, no validation episodes
        t_scenes = time.monotonic()
        for sid in scene_ids(cfg.env.scene_split)[: cfg.env.num_scenes]:
            trainer.library.get(sid)
        t_scenes = time.monotonic() - t_scenes
        trainer.run()
        if world > 1:
            dist.barrier()
        d0, t0 = trainer.decisions, time.monotonic()
        trainer.max_updates = warmup + updates
        trainer.run()
        if world > 1:
            dist.barrier()
        rate = (trainer.decisions - d0) / (time.monotonic() - t0)  # decisions counts every process
    return {
        "decisions_per_second": round(rate, 1),
        "nproc": world,
        "envs": cfg.ppo.num_envs,
        "steps": cfg.ppo.num_steps,
        "timed_updates": updates,
        "scene_generation_s": round(t_scenes, 1),
    }


def _worker(rank: int, world: int, port: int, names: list[str], preset: str, warmup: int, updates: int, out: str):
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world)
    try:
        result = {name: _measure(name, preset, warmup, updates, rank, world) for name in names}
    finally:
        dist.destroy_process_group()
    if rank == 0:
        Path(out).write_text(json.dumps(result))


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ros2 run avgen_policy benchmark", description=__doc__)
    p.add_argument("--configs", nargs="+", default=["av_nav", "av_wan", "av_gen"])
    p.add_argument("--preset", default="cpu")
    p.add_argument("--warmup", type=int, default=3, help="updates before timing (default 3)")
    p.add_argument("--updates", type=int, default=5, help="timed updates (default 5)")
    p.add_argument(
        "--nproc", type=int, help="data-parallel processes, as train --nproc (default: the presets' train.nproc)"
    )
    args = p.parse_args(argv)
    if (args.nproc is not None and args.nproc < 1) or args.updates < 1 or args.warmup < 0:
        raise ConfigError("--nproc and --updates must be at least 1, --warmup at least 0")
    # a wrong name fails here, before any process starts
    nprocs = {name: load_config(name, args.preset).train.nproc for name in args.configs}
    if args.nproc is None:
        if len(set(nprocs.values())) > 1:
            used = ", ".join(f"{n} {k}" for n, k in nprocs.items())
            raise ConfigError(f"the configs run different numbers of processes ({used}); choose one with --nproc")
        args.nproc = next(iter(nprocs.values()))
    out: dict = {"preset": args.preset, "cpus": os.cpu_count()}
    if args.nproc == 1:
        for name in args.configs:
            out[name] = _measure(name, args.preset, args.warmup, args.updates)
    else:
        import torch.multiprocessing as mp

        from avgen_policy.trainer import _free_port

        os.environ.setdefault("OMP_NUM_THREADS", "1")
        with tempfile.TemporaryDirectory() as tmp:
            result = Path(tmp) / "result.json"
            mp.spawn(
                _worker,
                args=(args.nproc, _free_port(), args.configs, args.preset, args.warmup, args.updates, str(result)),
                nprocs=args.nproc,
                join=True,
            )
            out.update(json.loads(result.read_text()))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
