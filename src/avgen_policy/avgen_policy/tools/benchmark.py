"""Measure training throughput (rollout + PPO updates, end to end) of the cpu presets; JSON out.

``decisions_per_second`` counts policy decisions: waypoints for AV-WaN / AV-GeN, low-level
actions for AV-NAV, over rollouts and PPO updates (validation, which a training run adds every
``val_every`` updates, is not timed). Before timing, every training scene is generated (a run
does that once, in its first minutes) and ``--warmup`` updates are run, 10 by default: the first
updates of a run fill the depth, BRIR and audio caches (and touch their memory for the first time).
With 3 of them the benchmark under-reported two AV-WaN processes' steady rate by a quarter (77
decisions/s, against 103-104 after 10 and 107 after 40, timed within the same hour). Process 0
shows a progress bar per phase on stderr; the JSON goes to stdout. ``--nproc N`` times N
data-parallel processes as ``train --nproc N`` runs them (DD-PPO over torch.distributed, one
gradient all-reduce per minibatch) and reports the decisions of all of them per second of wall
time. By default each config runs with its preset's own ``train.nproc`` (cpu presets: 1 for the
waypoint agents, whose two runs share a 2-core machine, 2 for AV-NAV); ``--nproc N`` times every
config with N.

Where the time goes: ``process_ms_per_decision`` is process 0's wall time per decision of its own,
and ``breakdown_ms_per_decision`` splits it into stages (exclusive times, biggest first, plus
``other``; see :mod:`avgen_policy.stages`): ``acoustic_intensity`` (the BRIR, audio and intensity
of every low-level step's pose, for the acoustic map), ``depth`` (renders and the depth cache),
``occupancy``, ``planner``, ``spectrogram``, ``afso_alternative``, ``policy_act``, ``ppo_update``
(with DD-PPO: including the wait for the other processes' gradients) and the rest.
``low_level_steps_per_decision`` is what one waypoint costs the simulator. ``--weights shipped``
starts from the shipped model's weights: a trained agent stops sooner than a random one, so its
episodes are shorter and it meets more new poses.

Compiled kernels against the reference (:mod:`avgen_sim.kernels`): by default every config is
timed twice in the same run, on the compiled kernels and then on the NumPy reference path, so the
ratios hold on a noisy machine. The row is the compiled run's; ``reference`` holds the reference
run's figures; ``simulation_ms_per_decision`` is everything but ``policy_act`` and ``ppo_update``;
``simulation_speedup`` is the reference's simulation time over the compiled one's, and
``simulation_share`` the compiled simulation's share of the process's time. ``kernel_warm_up_s``
is what compiling (first process on a machine) or loading (later ones) the kernels took.
``--kernels compiled`` or ``reference`` times one path only.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from avgen_common.config import ConfigError
from avgen_policy import checkpoint
from avgen_policy.config import load_config
from avgen_policy.stages import StageClock, stages_for
from avgen_policy.trainer import Trainer
from avgen_sim import kernels, machine
from avgen_sim.cli import tool
from avgen_sim.episodes import scene_ids


def weights_overrides(name: str, preset: str, spec: str | None) -> dict:
    """Config overrides that give the preset checkpoint ``spec``'s auxiliary goal head and its loss
    weight: a shipped model may carry the head while the preset leaves it off, and the benchmark
    then times the training that model had. Everything else (an ablation's missing projection
    head, another network size) must fit as it is. Empty without ``spec``."""
    if not spec:
        return {}
    agent = load_config(name, preset).agent
    path = checkpoint.resolve_model(agent if spec == "shipped" else spec)
    _, ckpt_cfg = checkpoint.member(checkpoint.load(path, expect_agent=agent)[0], 0, path)
    return {"model": {"goal_head": ckpt_cfg.model.goal_head}, "ppo": {"goal_coef": ckpt_cfg.ppo.goal_coef}}


def start_weights(policy, cfg, spec: str) -> str:
    """Load the weights of checkpoint ``spec`` (``shipped``: the shipped model of the config's agent)
    into ``policy``; returns the checkpoint's path. The benchmark then times the episodes of a
    trained agent (shorter ones, more resets and new poses) instead of a random one's."""
    path = checkpoint.resolve_model(cfg.agent if spec == "shipped" else spec)
    data, _ = checkpoint.member(checkpoint.load(path, expect_agent=cfg.agent)[0], 0, path)  # an ensemble's first
    checkpoint.load_weights(policy, data, path, f"the {cfg.name} network of this preset")
    return str(path)


def _measure(
    name: str,
    preset: str,
    warmup: int,
    updates: int,
    rank: int = 0,
    world: int = 1,
    breakdown: bool = True,
    weights: str | None = None,
    kernel_mode: str = "compiled",
) -> dict:
    import torch.distributed as dist

    kernels.select(kernel_mode)
    t_kernels = time.monotonic()
    kernels.warm_up()
    t_kernels = time.monotonic() - t_kernels
    overrides = {
        "train": {"val_every": 10**9, "checkpoint_every": 10**9, "kernels": kernel_mode},
        **weights_overrides(name, preset, weights),
    }
    cfg = load_config(name, preset, overrides)
    with tempfile.TemporaryDirectory() as tmp:
        # the trainer's progress bar (process 0, on stderr), one per phase
        trainer = Trainer(cfg, tmp, max_updates=warmup, rank=rank, world=world)
        source = start_weights(trainer.policy, cfg, weights) if weights else None
        trainer.validate_at_end = False  # rollouts and PPO updates only, no validation episodes
        t_scenes = time.monotonic()
        for sid in scene_ids(cfg.env.scene_split)[: cfg.env.num_scenes]:
            trainer.library.get(sid)
        t_scenes = time.monotonic() - t_scenes
        shown = trainer.progress
        trainer.progress_label, trainer.progress = f"benchmark {name}: warm-up", shown and warmup > 0
        trainer.run()
        trainer.progress_label, trainer.progress = f"benchmark {name}: timed", shown
        if world > 1:
            dist.barrier()
        clock = StageClock()
        if breakdown:
            clock.instrument(trainer, stages_for(trainer.env))
        d0, t0 = trainer.decisions, time.monotonic()
        trainer.max_updates = warmup + updates
        trainer.run()
        own = time.monotonic() - t0  # this process's rollouts and updates, before waiting for the others
        if world > 1:
            dist.barrier()
        rate = (trainer.decisions - d0) / (time.monotonic() - t0)  # decisions counts every process
        clock.restore()
    out = {
        "decisions_per_second": round(rate, 1),
        "nproc": world,
        "envs": cfg.ppo.num_envs,
        "steps": cfg.ppo.num_steps,
        "timed_updates": updates,
        "scene_generation_s": round(t_scenes, 1),
        "weights": source or "random (a fresh network)",
        "kernels": kernels.mode(),
    }
    if kernels.compiled():
        out["kernel_warm_up_s"] = round(t_kernels, 2)
    if breakdown:
        mine = (trainer.decisions - d0) // world  # this process's own decisions
        out["process_ms_per_decision"] = round(1000 * own / mine, 3)
        out["low_level_steps_per_decision"] = round(clock.low_steps / mine, 2)
        out["breakdown_ms_per_decision"] = parts = clock.breakdown(own, mine)
        network = parts.get("policy_act", 0.0) + parts.get("ppo_update", 0.0)
        out["simulation_ms_per_decision"] = round(out["process_ms_per_decision"] - network, 3)
    return out


def compare(compiled_row: dict, reference_row: dict) -> dict:
    """The compiled run's row with the reference run's figures and the ratios between them."""
    row = dict(compiled_row)
    keep = (
        "decisions_per_second",
        "process_ms_per_decision",
        "simulation_ms_per_decision",
        "breakdown_ms_per_decision",
    )
    row["reference"] = {k: reference_row[k] for k in keep if k in reference_row}
    if "simulation_ms_per_decision" in row and "simulation_ms_per_decision" in reference_row:
        sim, ref = row["simulation_ms_per_decision"], reference_row["simulation_ms_per_decision"]
        row["simulation_speedup"] = round(ref / sim, 2) if sim > 0 else None
        row["simulation_share"] = round(sim / row["process_ms_per_decision"], 3)
    row["decisions_speedup"] = round(row["decisions_per_second"] / reference_row["decisions_per_second"], 2)
    return row


def _worker(
    rank: int,
    world: int,
    port: int,
    names: list[str],
    preset: str,
    warmup: int,
    updates: int,
    out: str,
    breakdown: bool,
    weights: str | None,
    kernel_mode: str,
):
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world)
    try:
        result = {
            name: _measure(name, preset, warmup, updates, rank, world, breakdown, weights, kernel_mode)
            for name in names
        }
    finally:
        dist.destroy_process_group()
    if rank == 0:
        Path(out).write_text(json.dumps(result))


def _run_group(configs: list[str], nproc: int, args: argparse.Namespace, kernel_mode: str) -> dict:
    """Time ``configs`` with ``nproc`` data-parallel processes each; their rows by name."""
    if nproc == 1:
        a = args
        return {
            name: _measure(name, a.preset, a.warmup, a.updates, 0, 1, a.breakdown, a.weights, kernel_mode)
            for name in configs
        }
    import torch.multiprocessing as mp

    from avgen_policy.trainer import _free_port

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as tmp:
        result = Path(tmp) / "result.json"
        mp.spawn(
            _worker,
            args=(
                nproc,
                _free_port(),
                configs,
                args.preset,
                args.warmup,
                args.updates,
                str(result),
                args.breakdown,
                args.weights,
                kernel_mode,
            ),
            nprocs=nproc,
            join=True,
        )
        return json.loads(result.read_text())


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ros2 run avgen_policy benchmark", description=__doc__)
    p.add_argument(
        "--configs",
        nargs="+",
        default=["av_nav", "av_wan", "av_gen"],
        help="configs to time: names (train --list) or YAML files (default: av_nav av_wan av_gen)",
    )
    p.add_argument("--preset", default="cpu", help="preset of every config (default cpu)")
    p.add_argument(
        "--warmup",
        type=int,
        default=10,
        help="updates run before timing, while the depth, BRIR and audio caches fill (default 10)",
    )
    p.add_argument("--updates", type=int, default=5, help="timed updates (default 5)")
    p.add_argument(
        "--nproc", type=int, help="data-parallel processes, as train --nproc (default: each preset's train.nproc)"
    )
    p.add_argument(
        "--no-breakdown",
        dest="breakdown",
        action="store_false",
        help="leave out the per-stage times (their wrappers cost about 0.1 %% of the time)",
    )
    p.add_argument(
        "--weights",
        metavar="CKPT",
        help="start from these weights instead of a fresh network: a checkpoint file, or 'shipped' for "
        "the shipped model of each config's agent (times a trained agent's shorter episodes)",
    )
    kernels.add_argument(p, "time")
    args = p.parse_args(argv)
    if (args.nproc is not None and args.nproc < 1) or args.updates < 1 or args.warmup < 0:
        raise ConfigError("--nproc and --updates must be at least 1, --warmup at least 0")
    # a wrong name fails here, before any process starts
    nprocs = {name: load_config(name, args.preset).train.nproc for name in args.configs}
    if args.nproc is not None:
        nprocs = dict.fromkeys(args.configs, args.nproc)
    if args.weights:  # a wrong or unfitting checkpoint fails here too
        from avgen_policy.builders import build_policy

        for name in args.configs:
            cfg = load_config(name, args.preset, weights_overrides(name, args.preset, args.weights))
            start_weights(build_policy(cfg), cfg, args.weights)
    out: dict = {"preset": args.preset, "cpus": os.cpu_count()}
    modes = ["compiled", "reference"] if args.kernels == "both" else [args.kernels]
    for nproc in sorted(set(nprocs.values())):  # each config as its preset runs it, unless --nproc says
        group = [n for n in args.configs if nprocs[n] == nproc]
        rows = [_run_group(group, nproc, args, mode) for mode in modes]
        out.update(rows[0] if len(rows) == 1 else {n: compare(rows[0][n], rows[1][n]) for n in group})
    out["machine"] = machine.describe()  # speeds differ 2-3x between machines: a figure names its CPU
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
