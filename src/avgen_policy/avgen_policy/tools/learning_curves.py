"""Learning curves of training runs: a figure (training reward, SR / SPL, validation SR / SPL and
distance to goal against decisions) and, on stdout, JSON per run with its length, the means over
its last updates, its validations and the plateau test of the training reward (``--key``: of
another column of train.csv, such as ``imitation_accuracy`` for a run that imitates the oracle,
whose training reward is that of rollouts the oracle half drives).

Plateau: with windows of --window updates, the run has reached its plateau when the last window
improved on the one before by at most --tolerance of the whole gain (first window to best one).

Examples:
  ros2 run avgen_policy learning_curves runs/av_gen_cpu_s0
  ros2 run avgen_policy learning_curves runs/av_wan_cpu_s0 runs/av_gen_cpu_s0 --out curves.png --window 25
  ros2 run avgen_policy learning_curves runs/a runs/b --x minutes   # against wall time
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from avgen_common.config import ConfigError
from avgen_policy.curves import draw, load_run, summary
from avgen_sim.cli import tool


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_policy learning_curves",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("runs", nargs="+", help="run folders written by 'train' (train.csv, val.csv)")
    p.add_argument("--out", help="figure path (PNG; default <first run>/curves.png)")
    p.add_argument("--window", type=int, default=50, help="updates per window of the plateau test (default 50)")
    p.add_argument(
        "--tolerance", type=float, default=0.05, help="largest share of the gain the last window may add (0.05)"
    )
    p.add_argument(
        "--x", choices=("decisions", "updates", "minutes"), default="decisions", help="x axis (default decisions)"
    )
    p.add_argument(
        "--key",
        default="reward",
        help="train.csv column of the plateau test (default reward; imitation_accuracy for a DAgger run)",
    )
    p.add_argument("--json", help="also write the JSON to this file")
    args = p.parse_args(argv)
    if args.window < 1:
        raise ConfigError("--window must be at least 1")
    if not 0.0 <= args.tolerance <= 1.0:
        raise ConfigError("--tolerance must be within [0, 1]")
    logs = [load_run(r) for r in args.runs]
    out = draw(logs, args.out or Path(args.runs[0]) / "curves.png", window=args.window, x_axis=args.x)
    result = {"figure": str(out), "runs": [summary(g, args.window, args.tolerance, args.key) for g in logs]}
    text = json.dumps(result, indent=1)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
