"""Measure training throughput (rollout + PPO updates, end to end) of the cpu presets; JSON out.

``decisions_per_second`` counts policy decisions: waypoints for AV-WaN / AV-GeN, low-level
actions for AV-NAV, over rollouts and PPO updates (validation, which a training run adds every
``val_every`` updates, is not timed). The first updates (scene generation, cold caches) are
excluded. One process; ``train --nproc N`` runs N such processes.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from avgen_policy.config import load_config
from avgen_policy.trainer import Trainer
from avgen_sim.cli import tool


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ros2 run avgen_policy benchmark", description=__doc__)
    p.add_argument("--configs", nargs="+", default=["av_nav", "av_wan", "av_gen"])
    p.add_argument("--preset", default="cpu")
    p.add_argument("--warmup", type=int, default=3, help="updates before timing")
    p.add_argument("--updates", type=int, default=5, help="timed updates")
    args = p.parse_args(argv)
    out = {"preset": args.preset}
    for name in args.configs:
        cfg = load_config(name, args.preset, {"train": {"val_every": 10**9, "checkpoint_every": 10**9}})
        with tempfile.TemporaryDirectory() as tmp:
            trainer = Trainer(cfg, tmp, progress=False, max_updates=args.warmup)
            trainer.validate_at_end = False  # rollouts and PPO updates only, no validation episodes
            trainer.run()
            d0, t0 = trainer.decisions, time.monotonic()
            trainer.max_updates = args.warmup + args.updates
            trainer.run()
            rate = (trainer.decisions - d0) / (time.monotonic() - t0)
        out[name] = {"decisions_per_second": round(rate, 1), "envs": cfg.ppo.num_envs, "steps": cfg.ppo.num_steps}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
