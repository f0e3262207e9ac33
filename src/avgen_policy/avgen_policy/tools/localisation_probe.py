"""How well one step of binaural audio locates the sound (avgen_policy.localisation), as JSON.

Trains the agents' audio encoder to predict the egocentric bearing of the first arrival (the source
in line of sight, else the last portal) on the train homes with training sounds, and tests it on
the val homes with unheard (val) sounds; prints the errors in and out of sight, a chance level
(the same predictions shuffled), and the BRIRs' direct-to-rest energy ratios. Pass several heads
to compare them on the same poses and sounds, and several --features to compare what the encoder
sees: the agents' magnitude spectrogram (as log1p, the default input, or as log magnitudes,
model.spectrogram_log), the interaural coherence (the phase it drops), or magnitudes and phase.

Examples:
  ros2 run avgen_policy localisation_probe
  ros2 run avgen_policy localisation_probe --head spherical \\
      --head /usr/share/libmysofa/MIT_KEMAR_normal_pinna.sofa --train 8000 --val 2000
  ros2 run avgen_policy localisation_probe --features magnitude --features magnitude+phase --features phase
  ros2 run avgen_policy localisation_probe --features magnitude --features log_magnitude --train 6000
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from tqdm import tqdm

from avgen_policy.localisation import FEATURES, predict, render_samples, summarise, train_bearing
from avgen_sim.cli import tool
from avgen_sim.errors import AvgenError
from avgen_sim.machine import describe


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_policy localisation_probe",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--head",
        action="append",
        help="'spherical' (the default head) or a SOFA file (repeatable; default: spherical)",
    )
    p.add_argument(
        "--features",
        action="append",
        choices=FEATURES,
        help="what the encoder sees (repeatable; default: magnitude, the agents' default input)",
    )
    p.add_argument("--train", type=int, default=8000, help="training observations (default 8000)")
    p.add_argument("--val", type=int, default=2000, help="held-out observations (default 2000)")
    p.add_argument("--epochs", type=int, default=20, help="passes over the training observations (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the poses, sounds and network (default 0)")
    args = p.parse_args(argv)
    if args.train < 1 or args.val < 1 or args.epochs < 1:
        raise AvgenError("--train, --val and --epochs must be at least 1")
    heads = args.head or ["spherical"]
    for head in heads:
        if head != "spherical" and not Path(head).is_file():
            raise AvgenError(f"--head {head}: no such SOFA file (or give 'spherical')")
    torch.set_num_threads(1)
    results = []
    for head in heads:
        sofa = None if head == "spherical" else head
        start = time.monotonic()
        with tqdm(total=args.train + args.val, desc=f"render {Path(head).name}", unit="obs") as bar:
            train = render_samples("train", "train", args.train, args.seed, sofa, progress=bar)
            val = render_samples("val", "val", args.val, args.seed + 1, sofa, progress=bar)
        render_s = round(time.monotonic() - start, 1)
        for features in args.features or ["magnitude"]:
            start = time.monotonic()
            net = train_bearing(train, args.epochs, args.seed, features=features)
            results.append({"head": head, "features": features,
                            **summarise(predict(net, val, features), val, args.seed),
                            "render_s": render_s, "train_s": round(time.monotonic() - start, 1)})  # fmt: skip
    out = {
        "train": {"homes": "train", "sounds": "train", "observations": args.train},
        "val": {"homes": "val", "sounds": "val (unheard)", "observations": args.val},
        "epochs": args.epochs,
        "seed": args.seed,
        "heads": results,
        "machine": describe(),
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
