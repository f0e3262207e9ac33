"""What the network alone allows: the cost of a PPO (or DAgger) update and of acting, per decision,
under the CPU settings that change it; JSON out.

  ros2 run avgen_policy network_benchmark --configs av_nav av_wan av_gen

The training benchmark (``ros2 run avgen_policy benchmark``) times everything a run does; this
one takes one real rollout of each config's preset (collected by a short training run, so the
observations, oracle labels and AFSO alternatives are what training feeds the update) and then
times only the network on it, one variant after the other in the same process:

- ``baseline``: the preset as it trains (one torch thread, the preset's minibatches);
- ``threads_N``: ``torch.set_num_threads(N)`` (a process that has the machine to itself);
- ``channels_last``: the network's weights in NHWC order (its convolutions then run in NHWC);
- ``minibatches_M``: the rollout's environments split into M minibatches (M divides num_envs);
- ``torch_compile``: the update's forward pass through ``torch.compile`` (inductor; the GRU and the
  episode-segment loop stay eager, as Dynamo does not trace them; ``compile_s`` is the first,
  compiling update; a failure to compile is reported, not raised).

Each variant runs ``--repeats`` updates after one untimed one. ``update_ms_per_decision`` is an
update's wall time over the rollout's decisions (with DAgger's replayed rollouts, as the preset
has them: ``replay_passes``); ``act_ms_per_decision`` a batched forward step of every environment
over the environments; ``network_decisions_per_second`` = 1000 / (update + act), what one process
would reach if simulating cost nothing. Compare variants only within one run, on one machine: the
CPU model is in ``machine``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time

import torch

from avgen_common.config import ConfigError
from avgen_policy.agent import to_tensors
from avgen_policy.config import load_config
from avgen_policy.ppo import Rollout
from avgen_policy.trainer import Trainer
from avgen_sim import kernels, machine
from avgen_sim.cli import tool

VARIANTS = ("baseline", "threads_2", "channels_last", "minibatches", "torch_compile")


def collect_rollout(
    name: str, preset: str, updates: int, overrides: dict | None = None
) -> tuple[Trainer, Rollout, bool]:
    """A short training run of ``name``'s preset (no validation, no checkpoints) and the rollout
    of its last update, with whether that update imitated."""
    overrides = dict(overrides or {})
    overrides["train"] = {**overrides.get("train", {}), "val_every": 10**9, "checkpoint_every": 10**9}
    cfg = load_config(name, preset, overrides)
    kept: dict = {}
    with tempfile.TemporaryDirectory(prefix="avgen-netbench-") as tmp:  # the run's last.pt and logs
        trainer = Trainer(cfg, tmp, max_updates=updates, progress=False)
        trainer.validate_at_end = False
        update = trainer._update

        def keep(rollout: Rollout, imitate: bool, beta: float) -> dict:
            kept["rollout"], kept["imitate"] = rollout.copy(), imitate
            return update(rollout, imitate, beta)

        trainer._update = keep
        trainer.run()
        trainer._update = update
    return trainer, kept["rollout"], kept["imitate"]


def _time_update(trainer: Trainer, rollout: Rollout, imitate: bool, repeats: int) -> float:
    """Seconds per update on ``rollout``, DAgger's replay passes included (one untimed first)."""
    replays = trainer.config.imitation.replay if imitate else 0  # a run's steady state: a full replay

    def one() -> None:
        trainer.ppo.update(rollout, imitate=imitate)
        for _ in range(replays):
            trainer.ppo.update(rollout, replay=True)

    one()
    t0 = time.perf_counter()
    for _ in range(repeats):
        one()
    return (time.perf_counter() - t0) / repeats


def _time_act(trainer: Trainer, rollout: Rollout, repeats: int) -> float:
    """Seconds per batched forward step of every environment (the rollout's first observation)."""
    obs = {k: v[0] for k, v in rollout.obs.items()}
    tensors = to_tensors(obs, trainer.device)
    state = rollout.state0.to(trainer.device)
    masks = torch.ones(rollout.E, device=trainer.device)
    with torch.no_grad():
        trainer.policy(tensors, state, masks)
        t0 = time.perf_counter()
        for _ in range(repeats * 10):
            trainer.policy(tensors, state, masks)
    return (time.perf_counter() - t0) / (repeats * 10)


def measure(
    name: str, preset: str, variants: list[str], repeats: int, warmup: int, overrides: dict | None = None
) -> dict:
    """The variants' rows for one config (``overrides``: config sections, as ``train --set`` gives)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _measure(name, preset, variants, repeats, warmup, overrides)
    finally:
        torch.set_num_threads(threads)


def _measure(name: str, preset: str, variants: list[str], repeats: int, warmup: int, overrides: dict | None) -> dict:
    trainer, rollout, imitate = collect_rollout(name, preset, warmup, overrides)
    decisions = rollout.T * rollout.E
    base_cfg = trainer.ppo.config
    state = {k: v.clone() for k, v in trainer.policy.state_dict().items()}
    forward = trainer.ppo.forward
    out: dict = {
        "decisions_per_update": decisions,
        "imitation": imitate,
        "replay_passes": trainer.config.imitation.replay if imitate else 0,
        "preset_minibatches": base_cfg.minibatches,
        "variants": {},
    }

    def run(label: str, **extra) -> None:
        trainer.policy.load_state_dict(state)  # the same weights for every variant
        upd = _time_update(trainer, rollout, imitate, repeats)
        act = _time_act(trainer, rollout, repeats) / rollout.E
        row = {
            "update_ms_per_decision": round(1000 * upd / decisions, 3),
            "act_ms_per_decision": round(1000 * act, 3),
            "network_decisions_per_second": round(1.0 / (upd / decisions + act), 1),
            **extra,
        }
        out["variants"][label] = row

    for variant in variants:
        if variant == "baseline":
            run("baseline")
        elif variant.startswith("threads_"):
            n = int(variant.split("_", 1)[1])
            torch.set_num_threads(n)
            try:
                run(variant)
            finally:
                torch.set_num_threads(1)
        elif variant == "channels_last":
            trainer.policy.to(memory_format=torch.channels_last)
            try:
                run(variant)
            finally:
                trainer.policy.to(memory_format=torch.contiguous_format)
        elif variant == "minibatches":
            for m in (1, 2, 4, 8):
                if rollout.E % m or m == base_cfg.minibatches:
                    continue
                trainer.ppo.config = dataclasses.replace(base_cfg, minibatches=m)
                try:
                    run(f"minibatches_{m}")
                finally:
                    trainer.ppo.config = base_cfg
        elif variant == "torch_compile":
            t0 = time.perf_counter()
            try:
                trainer.ppo.forward = torch.compile(forward)
                trainer.ppo.update(rollout, imitate=imitate)  # compiles
                compile_s = round(time.perf_counter() - t0, 1)
                trainer.ppo.update(rollout, imitate=imitate)  # minibatches of other segment shapes
                run(variant, compile_s=compile_s)
            except Exception as exc:  # a compiler the machine lacks, a graph inductor cannot take
                out["variants"][variant] = {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"}
            finally:
                trainer.ppo.forward = forward
    base = out["variants"].get("baseline")
    if base:
        for row in out["variants"].values():
            if "update_ms_per_decision" in row:
                row["speedup_vs_baseline"] = round(
                    (base["update_ms_per_decision"] + base["act_ms_per_decision"])
                    / (row["update_ms_per_decision"] + row["act_ms_per_decision"]),
                    2,
                )
    return out


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_policy network_benchmark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--configs", nargs="+", default=["av_nav", "av_wan", "av_gen"], help="configs (default: all three agents)"
    )
    p.add_argument("--preset", default="cpu", help="preset of every config (default cpu)")
    p.add_argument(
        "--variants",
        nargs="+",
        default=list(VARIANTS),
        choices=VARIANTS,
        help="what to time (default: all; threads_2 means 2 torch threads)",
    )
    p.add_argument("--repeats", type=int, default=5, help="timed updates per variant (default 5)")
    p.add_argument("--warmup", type=int, default=3, help="training updates before the rollout is kept (default 3)")
    args = p.parse_args(argv)
    if args.repeats < 1 or args.warmup < 1:
        raise ConfigError("--repeats and --warmup must be at least 1")
    for name in args.configs:
        load_config(name, args.preset)  # a wrong name fails before any simulation
    kernels.warm_up()
    out: dict = {"preset": args.preset, "torch": torch.__version__}
    for name in args.configs:
        out[name] = measure(name, args.preset, args.variants, args.repeats, args.warmup)
    out["machine"] = machine.describe()
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
