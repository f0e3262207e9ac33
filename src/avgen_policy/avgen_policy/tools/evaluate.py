"""Evaluate an agent on fixed benchmark episodes, with 95 % confidence intervals.

Examples:
  ros2 run avgen_policy evaluate --checkpoint av_gen --split test_unheard --json results/av_gen.json
  ros2 run avgen_policy evaluate --checkpoint runs/av_wan/best.pt --split val_unheard --episodes 100 --json v.json
  ros2 run avgen_policy evaluate --checkpoint oracle --split test_heard --json oracle.json
  ros2 run avgen_policy evaluate --checkpoint waypoint_oracle --split test_unheard --episodes 200
  ros2 run avgen_policy evaluate --checkpoint goal_greedy --split val_unheard --episodes 100
  ros2 run avgen_policy evaluate --checkpoint runs/av_wan_goal/best.pt --goal-greedy --split val_unheard --episodes 100
  ros2 run avgen_policy evaluate --checkpoint av_gen --sounds ~/my_sounds --split test_unheard --json mine.json
  ros2 run avgen_policy evaluate --checkpoint av_gen --scene ~/maps/office.yaml --episodes 50 --json office.json
  ros2 run avgen_policy evaluate --checkpoint runs/s0/last.pt --checkpoint runs/s1/last.pt --split val_unheard
  ros2 run avgen_policy evaluate --checkpoint av_gen --split test_heard --by family

--checkpoint is a checkpoint file, a shipped model (av_nav, av_wan, av_gen) or a reference agent
(random; oracle, the shortest path action by action; waypoint_oracle, AV-WaN's maps and planner
driven by the geodesic waypoint oracle; goal_greedy, the same pipeline walking to the waypoint
nearest the true goal in a straight line). --goal-greedy makes a checkpoint with a goal head
(model.goal_head) walk toward where its head says the sound is, instead of following its actor:
how well it localises the sound. Several --checkpoint files act as one seed ensemble (their
log-probabilities averaged, as ship_model ships several --run). Prints a Markdown table and how
the episodes ended (found, a wrong STOP, the step limit; for the failures the median distance to
the goal, how many ended within 1 m of it and how many stood on the goal node without stopping
there, each row's reached_goal); --json
writes the summary and per-episode rows (and a .md table beside it); --by family|sound|scene adds
SR and SPL per group, hardest first; --pictures K draws the trajectories of the first K episodes.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from multiprocessing import get_context
from pathlib import Path

from avgen_policy.agent import acting
from avgen_policy.checkpoint import ensemble_payload, load, load_policy, resolve_model, save
from avgen_policy.devices import resolve_device
from avgen_policy.evaluation import (
    BREAKDOWNS,
    REFERENCE_AGENTS,
    breakdown,
    draw_trajectories,
    evaluate,
    markdown_breakdown,
    markdown_table,
    outcomes,
    outcomes_line,
    report,
    with_sounds,
)
from avgen_sim import kernels, machine, sounds
from avgen_sim.cli import tool
from avgen_sim.episodes import EPISODE_SPLITS, EpisodeSampler, load_split
from avgen_sim.errors import AvgenError
from avgen_sim.navgraph import NavGraphConfig
from avgen_sim.sounds import SoundBank
from avgen_sim.world import SceneLibrary


def _slice(args: tuple) -> tuple[list[dict], dict]:
    spec, episodes, envs, folder, seed, device, goal_greedy, temperature, stop_offset = args
    import torch

    torch.set_num_threads(1)
    bank = SoundBank(folder=folder) if folder else None
    rows, traj, _ = evaluate(
        spec,
        episodes,
        num_envs=envs,
        bank=bank,
        seed=seed,
        progress=False,
        device=device,
        goal_greedy=goal_greedy,
        temperature=temperature,
        stop_offset=stop_offset,
    )
    return rows, traj


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_policy evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--checkpoint",
        required=True,
        action="append",
        help="checkpoint file, shipped model name, random, oracle, waypoint_oracle or goal_greedy; repeat it "
        "to evaluate a seed ensemble of checkpoints",
    )
    p.add_argument(
        "--goal-greedy",
        action="store_true",
        help="walk toward the goal head's predicted sound position instead of following the actor",
    )
    p.add_argument(
        "--temperature",
        type=float,
        metavar="T",
        help="how a waypoint agent picks its waypoints: 0 the argmax, T > 0 samples softmax(logits / T) "
        "(default: the model's model.act_temperature; AV-NAV always samples at 1)",
    )
    p.add_argument(
        "--stop-offset",
        type=float,
        metavar="B",
        help="added to a waypoint agent's STOP logit before it picks (below 0: it needs more certainty to "
        "STOP; default: the model's model.act_stop_offset, 0 for a trained checkpoint)",
    )
    p.add_argument("--split", default="test_unheard", choices=sorted(EPISODE_SPLITS), help="benchmark split")
    p.add_argument("--episodes", type=int, help="only the first N episodes")
    p.add_argument("--sounds", metavar="DIR", help="use every sound of this folder (round-robin) instead")
    p.add_argument(
        "--scene", nargs="+", metavar="MAP", help="map_server YAMLs / scene files instead of the split's scenes"
    )
    p.add_argument("--json", metavar="OUT", help="write the summary and per-episode rows here")
    p.add_argument(
        "--by",
        action="append",
        choices=BREAKDOWNS,
        help="also give SR and SPL per sound family, sound or scene, hardest first (repeatable)",
    )
    p.add_argument("--pictures", type=int, default=0, metavar="K", help="draw the trajectories of the first K episodes")
    p.add_argument("--envs", type=int, default=8, help="parallel environments per process (default 8)")
    p.add_argument("--nproc", type=int, default=1, help="processes, each evaluating a slice of the episodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--device",
        default="cpu",
        help="where the network runs: cpu (default), cuda, cuda:N or auto (the simulation stays on the CPU)",
    )
    args = p.parse_args(argv)
    resolve_device(args.device)  # a device this machine lacks: one line, before any work
    if len(args.checkpoint) == 1:
        return _evaluate(args, args.checkpoint[0], None, args.checkpoint)
    if any(spec in REFERENCE_AGENTS for spec in args.checkpoint):
        raise AvgenError(f"an ensemble takes checkpoints, not the reference agents {', '.join(REFERENCE_AGENTS)}")
    if args.goal_greedy:
        raise AvgenError("an ensemble has no goal head: evaluate its members one by one with --goal-greedy")
    with tempfile.TemporaryDirectory(prefix="avgen-ensemble-") as tmp:
        datas = [load(spec)[0] for spec in args.checkpoint]
        paths = [resolve_model(spec) for spec in args.checkpoint]
        path = save(Path(tmp) / "ensemble.pt", ensemble_payload(datas, paths))
        stems = [p.stem for p in paths]
        if len(set(stems)) < len(stems):  # runs/s0/last.pt and runs/s1/last.pt: name the folders too
            stems = [f"{p.parent.name}/{p.stem}" for p in paths]
        return _evaluate(args, str(path), f"ensemble of {', '.join(stems)}", [str(p) for p in paths])


def _evaluate(args: argparse.Namespace, agent: str, label: str | None, checkpoints: list[str]) -> int:
    config = policy = None
    if agent not in REFERENCE_AGENTS:
        policy, config, _ = load_policy(agent)  # fail early and clearly on a bad checkpoint
    if args.goal_greedy and (config is None or config.agent == "av_nav" or getattr(policy, "goal", None) is None):
        raise AvgenError(
            f"--goal-greedy needs an AV-WaN / AV-GeN checkpoint with a goal head (model.goal_head), not {agent}"
        )
    temperature = args.temperature
    if temperature is not None:
        if config is None or config.agent == "av_nav":
            raise AvgenError(f"--temperature is for AV-WaN / AV-GeN checkpoints (AV-NAV samples at 1), not {agent}")
        if not temperature >= 0.0:
            raise AvgenError(f"--temperature must be 0 (the argmax) or positive, got {temperature}")
    stop_offset = args.stop_offset
    if stop_offset is not None:
        if config is None or config.agent == "av_nav":
            raise AvgenError(f"--stop-offset is for AV-WaN / AV-GeN checkpoints, not {agent}")
        if not math.isfinite(stop_offset):
            raise AvgenError(f"--stop-offset must be a finite number, got {stop_offset}")
    grid = config.env.grid_size if config is not None else 1.0
    library = SceneLibrary(nav=NavGraphConfig(grid_size=grid))
    _split_scenes, split_sounds, _ = EPISODE_SPLITS[args.split]
    if args.scene:
        n = args.episodes or 100
        sound_pool = sounds.split_ids(split_sounds)
        sampler = EpisodeSampler(library, [str(Path(s)) for s in args.scene], sound_pool, seed=args.seed)
        episodes = [sampler.sample() for _ in range(n)]
        split_label = f"{args.split}@{'+'.join(Path(s).stem for s in args.scene)}"
    else:
        episodes = load_split(args.split)[: args.episodes]
        split_label = args.split
    folder = None
    if args.sounds:
        bank = SoundBank(folder=args.sounds)  # errors here: empty folder, no usable file
        folder = args.sounds
        episodes = with_sounds(episodes, bank.folder_ids)
        split_label += f"@sounds:{Path(args.sounds).name}"
    if not episodes:
        raise AvgenError("no episodes to evaluate")
    nproc = max(1, min(args.nproc, len(episodes)))
    chunks = [episodes[i::nproc] for i in range(nproc)]
    started = time.monotonic()
    how = (args.goal_greedy, temperature, stop_offset)  # how the agent acts, the same in every process
    if nproc == 1:
        results = [_slice((agent, episodes, args.envs, folder, args.seed, args.device, *how))]
    else:
        with get_context("spawn").Pool(nproc) as pool:
            jobs = [(agent, c, args.envs, folder, args.seed + i, args.device, *how) for i, c in enumerate(chunks)]
            results = pool.map(_slice, jobs)
            pool.close()  # let the workers exit on their own: terminate() leaks their semaphores (a warning)
            pool.join()
    rows_by_id, trajectories = {}, {}
    for rows, traj in results:
        rows_by_id.update({r["episode_id"]: r for r in rows})
        trajectories.update(traj)
    rows = [rows_by_id[e.episode_id] for e in episodes]
    kind = config.agent if config is not None else agent
    name = agent if agent in REFERENCE_AGENTS else f"{kind} ({label or Path(agent).stem})"
    if args.goal_greedy:
        name += ", goal-greedy"
    if temperature is not None:
        name += f", temperature {temperature:g}"
    if stop_offset is not None:
        name += f", STOP offset {stop_offset:g}"
    result = report(rows, name, split_label)
    if config is not None:
        result["acting"] = acting(config, temperature, stop_offset)  # argmax or sampled; the STOP offset
    result["checkpoints"] = checkpoints
    result["wall_s"] = round(time.monotonic() - started, 1)
    result["nproc"] = nproc
    result["kernels"] = kernels.mode()
    result["machine"] = machine.describe()
    result["outcomes"] = outcomes(rows)
    table = markdown_table([result]) + "\n\n" + outcomes_line(result["outcomes"])
    for by in dict.fromkeys(args.by or []):  # each once, in the order given
        result.setdefault("by", {})[by] = breakdown(rows, by)
        table += "\n\n" + markdown_breakdown(result["by"][by], by)
    print(table)
    print(
        f"{len(rows)} episodes in {result['wall_s']:.0f} s with {nproc} process{'es' if nproc > 1 else ''} "
        f"({kernels.mode()} kernels, {machine.cpu_model()})"
    )
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1))
        out.with_suffix(".md").write_text(table + "\n")
        if args.pictures:
            drawn = draw_trajectories(
                episodes,
                trajectories,
                library,
                out.with_suffix("").parent / "pictures",
                [e.episode_id for e in episodes[: args.pictures]],
                Path(agent).stem,  # an ensemble's temporary file is ensemble.pt
            )
            for path in drawn:
                print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
