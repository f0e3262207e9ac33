"""Train an agent: AV-NAV, AV-WaN, AV-GeN or an ablation, with a preset sized for a GPU server
(``paper``: the thesis' sizes and step counts) or for this kind of machine (``cpu``).

Examples:
  ros2 run avgen_policy train --config av_gen --preset cpu --out runs/av_gen
  ros2 run avgen_policy train --config av_gen --preset cpu --out runs/av_gen --resume
  ros2 run avgen_policy train --config av_wan --nproc 2 --seed 3 --out runs/av_wan_s3
  ros2 run avgen_policy train --list
  ros2 run avgen_policy train --config av_gen --preset paper --set train.device=cuda
  ros2 run avgen_policy train --config av_gen --out runs/ft_m2 --set train.init=av_gen train.init_member=2 \
      imitation.probe_goal=true imitation.updates=60 ppo.updates=60
  torchrun --nnodes 2 --nproc-per-node 4 --rdzv-backend c10d --rdzv-endpoint HOST:29400 \
      $(ros2 pkg prefix avgen_policy)/lib/avgen_policy/train --config av_gen --preset paper --out runs/big

Writes train.csv / val.csv, TensorBoard events (tb/), last.pt and best.pt into --out.
``train.init`` starts from a checkpoint's weights, or one member's of a shipped ensemble (a fine-tune;
the weights must fit the run's model section). ``imitation.probe_goal``: the waypoint oracle steps
off the goal and back before its STOP, which teaches the policy to compare what it hears there.
Under torchrun (its RANK / WORLD_SIZE / MASTER_ADDR environment) every process joins torchrun's
group instead of spawning --nproc processes; rank 0 writes the run folder. docs/training_at_scale.md.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import yaml

from avgen_common.config import ConfigError, to_dict
from avgen_policy.config import available, load_config
from avgen_policy.devices import resolve_device, torchrun_world
from avgen_sim.cli import tool


def parse_set(items: list[str]) -> dict:
    """``--set ppo.updates=10 env.num_scenes=3`` -> nested overrides (values parsed as YAML)."""
    out: dict = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got '{item}'")
        key, value = item.split("=", 1)
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = _scalar(value)
    return out


def _scalar(text: str):
    """A --set value as YAML, except that ``7e-4`` is the number a user means (YAML 1.1, which
    PyYAML reads, takes an exponent without a dot for a string)."""
    value = yaml.safe_load(text)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    return value


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_policy train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--config", default="av_gen", help="agent or ablation name, or a YAML file (default av_gen)")
    p.add_argument("--preset", default="cpu", choices=("cpu", "paper"), help="sizes and step counts (default cpu)")
    p.add_argument("--seed", type=int, help="seed of the run (default: the config's train.seed)")
    p.add_argument("--out", help="run folder (default runs/<config>_<preset>_s<seed>)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its last.pt, with the same config; --set may raise its budget "
        "(ppo.updates, imitation.updates, train.max_minutes) to let a finished run go on, and change "
        "train.keep_every (how often copies are kept)",
    )
    p.add_argument(
        "--nproc",
        type=int,
        help="data-parallel processes (DD-PPO over torch.distributed); default: the preset's train.nproc",
    )
    p.add_argument(
        "--set",
        nargs="+",
        action="extend",
        default=[],
        metavar="KEY=VALUE",
        help="override config values, e.g. --set ppo.updates=50 ppo.lr=1e-3 (repeatable; each one counts)",
    )
    p.add_argument(
        "--max-updates", type=int, help="stop after this many updates (the schedules still span the config's)"
    )
    p.add_argument("--list", action="store_true", help="list the available configs and exit")
    p.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    args = p.parse_args(argv)
    if args.list:
        for name in available():
            print(name)
        return 0
    launched = torchrun_world()
    if launched is not None and args.nproc is not None:
        raise ConfigError("--nproc spawns processes itself: under torchrun give --nproc-per-node to torchrun instead")
    # --nproc N is train.nproc=N: part of the config, so a --resume with another process count is refused
    # (under torchrun the world size is, for the same reason)
    nproc = launched[1] if launched is not None else args.nproc
    sets = args.set + ([f"train.nproc={nproc}"] if nproc is not None else [])
    config = load_config(args.config, args.preset, parse_set(sets))
    if args.print_config:
        print(json.dumps(to_dict(config), indent=1))
        return 0
    resolve_device(config.train.device)  # a device this machine lacks: one line, before anything is written
    # the trainer (and torch, seconds of start-up) only once the arguments and the config are good
    from avgen_policy.trainer import RunLock, check_run_folder, run_under_torchrun, train

    seed = config.train.seed if args.seed is None else args.seed
    out = args.out or f"runs/{config.name}_{args.preset}_s{seed}"
    command = ["ros2", "run", "avgen_policy", "train", *(sys.argv[1:] if argv is None else argv)]
    if launched is not None:
        stats = run_under_torchrun(config, out, seed, args.resume, args.max_updates, "torchrun " + shlex.join(command))
        if launched[0] == 0:
            print(_summary(out, stats))
        return 0
    check_run_folder(config, out, args.resume, announce=True)  # before anything is written
    if config.train.init and not args.resume:  # weights a fine-tune cannot start from: before command.txt
        from avgen_policy.checkpoint import check_init

        check_init(config)
    with RunLock(out):  # another training in this folder: fail before touching command.txt
        with open(Path(out) / "command.txt", "a") as f:  # how the run was started (and resumed): cards cite it
            f.write(shlex.join(command) + "\n")
        stats = train(config, out, seed=seed, resume=args.resume, max_updates=args.max_updates)
    print(_summary(out, stats))
    return 0


def _summary(out: str, stats: dict) -> str:
    return json.dumps({"out": out, **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in stats.items()}})


if __name__ == "__main__":
    raise SystemExit(main())
