"""Run the whole AV-GeN node graph and drive benchmark episodes through it.

  ros2 run avgen_bringup stack --episodes 5 --split test_unheard --checkpoint av_gen

Starts sim_node, occupancy_node, acoustic_node, planner_node and policy_node as separate
processes (``ros2 run``, parameter files from avgen_bringup/config), waits until the graph is up,
runs the episodes (one line each, then a summary table with 95 % intervals), writes trajectory
pictures, restarts a node that dies (with backoff, saying why) and stops everything cleanly on
Ctrl-C. AV-NAV checkpoints act on low-level actions themselves: no planner is started then.
Output folder (--out): episodes.json, summary.md, pictures/, logs/<node>.log.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time
from pathlib import Path

from ament_index_python.packages import get_package_share_directory

from avgen_bringup.episodes import EpisodeClient, odom_to_map
from avgen_bringup.supervisor import NodeSpec, Supervisor
from avgen_policy.checkpoint import load
from avgen_policy.stats import summarise
from avgen_sim.cli import tool
from avgen_sim.episodes import EPISODE_SPLITS, load_split
from avgen_sim.errors import AvgenError

NODES = [
    ("sim_node", "avgen_sim"),
    ("occupancy_node", "avgen_perception"),
    ("acoustic_node", "avgen_perception"),
    ("planner_node", "avgen_planner"),
    ("policy_node", "avgen_policy"),
]


def node_specs(checkpoint: str, config_dir: Path, waypoints: bool, overrides: dict | None = None) -> list[NodeSpec]:
    specs = []
    for executable, package in NODES:
        if executable == "planner_node" and not waypoints:
            continue
        params = dict((overrides or {}).get(executable, {}))
        if executable == "policy_node":
            params.setdefault("checkpoint", checkpoint)
        specs.append(NodeSpec(executable, package, executable, str(config_dir / f"{executable}.yaml"), params))
    return specs


def parse_overrides(items: list[str]) -> dict[str, dict[str, str]]:
    """``NODE:NAME=VALUE`` strings to ``{node: {name: value}}`` (clear error otherwise)."""
    names = {n for n, _ in NODES}
    out: dict[str, dict[str, str]] = {}
    for item in items:
        node, sep, rest = item.partition(":")
        name, eq, value = rest.partition("=")
        if not sep or not eq or not name:
            raise AvgenError(f"--param {item!r}: expected NODE:NAME=VALUE, e.g. sim_node:sim.max_steps=100")
        if node not in names:
            raise AvgenError(f"--param {item!r}: unknown node '{node}' (one of {', '.join(sorted(names))})")
        out.setdefault(node, {})[name] = value
    return out


def expected_topics(waypoints: bool) -> dict[str, int]:
    """Topic -> how many of the stack's nodes subscribe to it. The graph is up when every topic
    has a publisher and that many subscribers: the first messages of an episode then find their
    readers instead of being lost (sensor QoS is volatile) and waiting for a re-publication."""
    # subscribers: acoustic_node and policy_node (audio); occupancy_node (depth; policy_node too for
    # AV-NAV); occupancy_node, acoustic_node, policy_node (+ planner_node) (odom and episode);
    # planner_node and policy_node (maps, AV-WaN / AV-GeN); sim_node (action)
    topics = {"/avgen/audio": 2, "/camera/depth/image_raw": 2, "/odom": 3, "/avgen/episode": 3}
    topics.update({"/avgen/occupancy": 0, "/avgen/acoustic_map": 0, "/avgen/action": 1})
    if waypoints:
        topics.update({"/camera/depth/image_raw": 1, "/odom": 4, "/avgen/episode": 4})
        topics.update({"/avgen/occupancy": 2, "/avgen/acoustic_map": 1})
        topics.update({"/avgen/decision_request": 1, "/avgen/waypoint": 1})
    return topics


def markdown(summary: dict, label: str) -> str:
    def cell(key: str, scale: float = 100.0) -> str:
        m = summary[key]
        return f"{m['mean'] * scale:.1f} [{m['ci95'][0] * scale:.1f}, {m['ci95'][1] * scale:.1f}]"

    return (
        "| run | episodes | SR % | SPL % | SNA % |\n|---|---|---|---|---|\n"
        f"| {label} | {summary['episodes']} | {cell('sr')} | {cell('spl')} | {cell('sna')} |"
    )


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_bringup stack", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--episodes", type=int, default=5, help="number of episodes (default 5)")
    p.add_argument("--split", default="test_unheard", choices=sorted(EPISODE_SPLITS))
    p.add_argument("--start", type=int, default=0, help="index of the first episode (default 0)")
    p.add_argument("--checkpoint", default="av_gen", help="checkpoint file or shipped model (default av_gen)")
    p.add_argument("--out", help="output folder (default runs/stack-<time>)")
    p.add_argument("--episode-timeout", type=float, default=300.0, help="wall seconds per episode (default 300)")
    p.add_argument("--graph-timeout", type=float, default=60.0, help="wall seconds for the graph to come up")
    p.add_argument("--no-pictures", action="store_true")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NODE:NAME=VALUE",
        help="override a node parameter (repeatable), e.g. sim_node:sim.max_steps=100",
    )
    args = p.parse_args(argv)
    overrides = parse_overrides(args.param)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    _, config = load(args.checkpoint)  # a clear error now rather than a crashing policy node later
    waypoints = config.agent != "av_nav"
    episodes = load_split(args.split)[args.start : args.start + args.episodes]
    if not episodes:
        raise AvgenError(f"{args.split} has no episodes from index {args.start}")
    out = Path(args.out or f"runs/stack-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    config_dir = Path(get_package_share_directory("avgen_bringup")) / "config"
    supervisor = Supervisor(node_specs(args.checkpoint, config_dir, waypoints, overrides), out / "logs")
    stop = {"now": False}

    def interrupt(signum, frame):
        stop["now"] = True

    previous = signal.signal(signal.SIGINT, interrupt)
    client = None
    rows = []
    try:
        supervisor.start()
        client = EpisodeClient()

        def tick() -> None:
            if stop["now"]:
                raise KeyboardInterrupt
            supervisor.poll()

        missing = client.wait_for_graph(expected_topics(waypoints), args.graph_timeout, tick)
        if missing:
            raise AvgenError(
                f"the graph did not come up within {args.graph_timeout:.0f} s: missing "
                f"{', '.join(missing)} (see {out / 'logs'})"
            )
        print(f"graph up: {', '.join(supervisor.procs)}", flush=True)
        for i, ep in enumerate(episodes):
            index = args.start + i
            r = client.run_episode(args.split, index, args.episode_timeout, tick)
            rows.append({**r.row(), "scene_id": ep.scene_id, "sound_id": ep.sound_id})
            print(
                f"episode {r.episode_id}  {'success' if r.success else 'failure':7s}  SPL {r.spl:.2f}  "
                f"SNA {r.sna:.2f}  actions {r.num_actions:3d}  {r.reason}  ({r.wall_s:.1f} s)",
                flush=True,
            )
            if not args.no_pictures and r.trajectory_odom:
                from avgen_sim.episodes import resolve
                from avgen_sim.navgraph import HEADING_YAW
                from avgen_sim.topdown import draw_scene
                from avgen_sim.world import SceneLibrary

                res = resolve(ep, SceneLibrary())
                g = res.entry.graph
                pts = odom_to_map(r.trajectory_odom, ep.start, HEADING_YAW[ep.start_heading])
                nodes = [n for n in (g.node_at(float(x), float(y)) for x, y in pts) if n >= 0]
                (out / "pictures").mkdir(exist_ok=True)
                draw_scene(
                    res.entry.scene,
                    g,
                    out / "pictures" / f"{r.episode_id.replace('/', '_')}.png",
                    start=(res.start_node, ep.start_heading),
                    goal=res.goal_node,
                    trajectory=nodes,
                    shortest_path=g.shortest_path(res.start_node, res.goal_node),
                    title=f"{config.agent} through ROS: {r.episode_id} ({'success' if r.success else r.reason})",
                )
    except KeyboardInterrupt:
        print("interrupted: stopping the graph", file=sys.stderr)
    finally:
        signal.signal(signal.SIGINT, previous)
        if client is not None:
            client.close()
        supervisor.stop()
    if rows:
        summary = summarise([{**r, "num_actions": r["num_actions"]} for r in rows])
        table = markdown(summary, f"{config.agent} ({Path(args.checkpoint).stem}) via ROS, {args.split}")
        print(table)
        (out / "summary.md").write_text(table + "\n")
        (out / "episodes.json").write_text(
            json.dumps({"summary": summary, "rows": rows, "restarts": supervisor.events}, indent=1)
        )
        print(
            f"results: {out}/episodes.json, {out}/summary.md"
            + ("" if args.no_pictures else f", pictures: {out}/pictures")
        )
    return 0 if not stop["now"] else 130


if __name__ == "__main__":
    raise SystemExit(main())
