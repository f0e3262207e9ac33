"""The last metre: how well what an agent hears tells the goal node from the nodes 1 m away.

The listener stands on each episode's goal node and on nodes 1 m and 2 m from it (geodesic; four
headings each) and hears the episode's sound as the agents do. Printed as JSON, overall and per
sound family, for five cues (the observed spectrogram's mean, the acoustic map's intensity, the
audio's log RMS, the interaural coherence, the BRIR's direct-to-reverberant ratio in dB): the
mean at 0 / 1 / 2 m; auc_goal_vs_1m, how often
one observation at the goal exceeds one 1 m away (0.5: no information); and, within an episode,
how often the goal exceeds a 1 m neighbour at the same heading or averaged over four headings
(what comparing visited poses tells). No policy is involved: this is the information a STOP on
the goal node can rest on.

Examples:
  ros2 run avgen_sim goal_cues --split val_unheard --episodes 80
  ros2 run avgen_sim goal_cues --split val_unheard --episodes 40 --sounds ~/my_sounds
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

from tqdm import tqdm

from avgen_sim.audio import AudioRenderer
from avgen_sim.cli import tool
from avgen_sim.episodes import EPISODE_SPLITS, load_split
from avgen_sim.errors import EpisodeError
from avgen_sim.goal_cues import goal_cues
from avgen_sim.sounds import SoundBank
from avgen_sim.world import SceneLibrary


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_sim goal_cues", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--split", default="val_unheard", choices=EPISODE_SPLITS, help="benchmark split (default val_unheard)"
    )
    p.add_argument("--episodes", type=int, default=80, help="the first N episodes of the split (default 80)")
    p.add_argument("--nodes-per-ring", type=int, default=4, help="nodes heard at 0, 1 and 2 m each (default 4)")
    p.add_argument("--sounds", metavar="DIR", help="every sound of this folder (round-robin) instead of the split's")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.nodes_per_ring < 1:
        raise EpisodeError("--episodes and --nodes-per-ring must be at least 1")
    episodes = load_split(args.split)[: args.episodes]
    bank = None
    if args.sounds:
        bank = SoundBank(folder=args.sounds)
        if not bank.folder_ids:
            raise EpisodeError(f"{args.sounds}: no usable sound in this folder")
        ids = bank.folder_ids
        episodes = [replace(e, sound_id=ids[i % len(ids)]) for i, e in enumerate(episodes)]
    with tqdm(total=len(episodes), desc="goal cues", unit="ep", leave=False) as bar:
        out = goal_cues(
            episodes,
            SceneLibrary(),
            AudioRenderer(bank=bank),
            nodes_per_ring=args.nodes_per_ring,
            progress=lambda n: bar.update(n - bar.n),
        )
    out["split"] = args.split if not args.sounds else f"{args.split} with the sounds of {args.sounds}"
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
