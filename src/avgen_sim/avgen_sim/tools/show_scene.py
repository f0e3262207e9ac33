"""Draw a scene from above (PNG): walls, furniture, the navigation graph, optionally an episode.

Examples:
  ros2 run avgen_sim show_scene --scene home-v1-00003 --out home.png
  ros2 run avgen_sim show_scene --scene /path/to/map.yaml --grid 0.5 --out map.png
  ros2 run avgen_sim show_scene --episode test_unheard/17 --out ep.png
"""

from __future__ import annotations

import argparse

from avgen_sim.cli import tool
from avgen_sim.episodes import load_split
from avgen_sim.errors import EpisodeError
from avgen_sim.navgraph import NavGraphConfig
from avgen_sim.topdown import draw_episode, draw_scene
from avgen_sim.world import SceneLibrary


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_sim show_scene", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--scene", help="home-v1-<seed>, a map_server .yaml, or a scene .json")
    what.add_argument("--episode", help="a benchmark episode, SPLIT/INDEX (e.g. test_unheard/17)")
    p.add_argument("--grid", type=float, default=1.0, help="navigation grid size [m] (default 1.0; 0.5 as Replica)")
    p.add_argument("--labels", action="store_true", help="label furniture")
    p.add_argument("--save-scene", metavar="JSON", help="also save the scene as an avgen-scene JSON file")
    p.add_argument("--out", required=True, help="output PNG")
    return p


@tool
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    library = SceneLibrary(nav=NavGraphConfig(grid_size=args.grid))
    if args.episode:
        split, _, index = args.episode.partition("/")
        episodes = load_split(split)
        if not index.isdigit() or int(index) >= len(episodes):
            raise EpisodeError(f"{args.episode}: {split} has episodes 0..{len(episodes) - 1}")
        ep = episodes[int(index)]
        title = f"{ep.episode_id}: {ep.scene_id}, sound {ep.sound_id}, geodesic {ep.geodesic:.0f} m"
        draw_episode(ep, library, args.out, title, show_labels=args.labels)
        entry = library.get(ep.scene_id)
    else:
        entry = library.get(args.scene)
        draw_scene(
            entry.scene,
            entry.graph,
            args.out,
            show_labels=args.labels,
            title=f"{entry.scene.scene_id}: {entry.graph.num_nodes} nodes, {len(entry.scene.rooms)} rooms",
        )
    if args.save_scene:
        entry.scene.save(args.save_scene)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
