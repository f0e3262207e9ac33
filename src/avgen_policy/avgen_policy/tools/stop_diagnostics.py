"""Where an agent's STOP stands: the policy is sampled, as in training, on training episodes (a
decision is a waypoint for av_wan / av_gen, a low-level action for av_nav); printed as JSON: the
STOP probability at the goal node and elsewhere, how many episodes reach the goal node (or come
within 1 m), how many end with a STOP, SR and distances.

A policy that reaches the goal node in most episodes but has a STOP probability of ~1e-4 there has
let STOP die: it can never meet the success reward (train.csv's stop_prob shows the same during
training).

Examples:
  ros2 run avgen_policy stop_diagnostics --checkpoint av_wan
  ros2 run avgen_policy stop_diagnostics --checkpoint av_nav --decisions 500
  ros2 run avgen_policy stop_diagnostics --checkpoint runs/av_wan_s0/last.pt --decisions 300 --envs 8
"""

from __future__ import annotations

import argparse
import json

import torch

from avgen_policy.checkpoint import load_policy
from avgen_policy.diagnostics import stop_behaviour
from avgen_sim.cli import tool
from avgen_sim.errors import AvgenError


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_policy stop_diagnostics",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--checkpoint", required=True, help="checkpoint file or shipped model (av_nav, av_wan, av_gen)")
    p.add_argument("--decisions", type=int, default=300, help="decisions per environment (default 300)")
    p.add_argument("--envs", type=int, default=8, help="parallel environments (default 8)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled actions and episodes (default 0)")
    args = p.parse_args(argv)
    if args.decisions < 1 or args.envs < 1:
        raise AvgenError("--decisions and --envs must be at least 1")
    torch.set_num_threads(1)
    policy, config, _ = load_policy(args.checkpoint)
    result = stop_behaviour(policy, config, args.decisions, args.envs, args.seed)
    print(json.dumps({"checkpoint": args.checkpoint, **result}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
