"""Run the whole AV-GeN node graph and drive benchmark episodes through it.

  ros2 run avgen_bringup stack --episodes 5 --split test_unheard --checkpoint av_gen

Starts sim_node, occupancy_node, acoustic_node, planner_node and policy_node as separate
processes (``ros2 run``, parameter files from avgen_bringup/config), brings them up through their
lifecycle (configure all, then activate all, in that order: avgen_bringup.lifecycle_manager),
runs the episodes (one line each, then a summary table with 95 % intervals), writes trajectory
pictures, restarts a node that dies or stops sending heartbeats (with backoff, saying why) and
re-activates it, and stops everything cleanly on Ctrl-C. AV-NAV checkpoints act on low-level
actions themselves: no planner is started then.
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

from avgen_bringup.episodes import EpisodeClient, EpisodeResult, odom_to_map
from avgen_bringup.lifecycle_manager import LifecycleError, LifecycleManager, ManagedGraph
from avgen_bringup.supervisor import NodeSpec, Supervisor
from avgen_policy.checkpoint import load
from avgen_policy.stats import format_interval, summarise
from avgen_sim.cli import tool
from avgen_sim.episodes import EPISODE_SPLITS, load_split
from avgen_sim.errors import AvgenError

NODES = [
    ("sim_node", "avgen_sim"),
    ("occupancy_node", "avgen_perception"),
    ("acoustic_node", "avgen_perception"),
    ("planner_node", "avgen_planner"),
    ("policy_node", "avgen_policy"),
    ("navigator_node", "avgen_bringup"),
]


def node_specs(checkpoint: str, config_dir: Path, waypoints: bool, overrides: dict | None = None) -> list[NodeSpec]:
    """The graph's nodes in bring-up order, started for a lifecycle manager (``autostart:=false``)."""
    specs = []
    for executable, package in NODES:
        if executable == "planner_node" and not waypoints:
            continue
        params = {"autostart": "false", **(overrides or {}).get(executable, {})}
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


def managed_graph(specs: list[NodeSpec], log_dir: Path, client: EpisodeClient, bond_timeout: float) -> ManagedGraph:
    """The nodes of ``specs`` as processes under a lifecycle manager that spins ``client``'s node."""
    manager = LifecycleManager(
        client.node, [s.name for s in specs], lambda c, t: client.spin_until(c, t), bond_timeout=bond_timeout
    )
    return ManagedGraph(Supervisor(specs, log_dir), manager)


def goal_lost(graph: ManagedGraph, navigator: str = "navigator_node"):
    """``lost()`` for one goal: the navigator's process died (and was restarted) since the goal
    was sent, so the goal is gone with it and no result will come."""
    since = len(graph.events)

    def lost() -> str:
        for e in graph.events[since:]:
            name, _, what = e.partition(": ")
            if name == navigator and ("killed" in what or "exited" in what or "restarted" in what):
                return "navigator_node restarted mid-episode: the goal was lost"
        return ""

    return lost


def markdown(summary: dict, label: str) -> str:
    cells = " | ".join(format_interval(summary[k], 100.0) for k in ("sr", "spl", "sna"))
    header = "| run | episodes | SR % | SPL % | SNA % |\n|---|---|---|---|---|\n"
    return f"{header}| {label} | {summary['episodes']} | {cells} |"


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
    p.add_argument(
        "--bond-timeout",
        type=float,
        default=10.0,
        help="wall seconds without a heartbeat after which an active node is killed and restarted (default 10: "
        "Nav2's bond uses 4, but here a reset that builds a new scene can hold sim_node's executor for seconds "
        "on a loaded 2-core machine)",
    )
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
    specs = node_specs(args.checkpoint, config_dir, waypoints, overrides)
    stop = {"now": False}

    def interrupt(signum, frame):
        stop["now"] = True

    previous = signal.signal(signal.SIGINT, interrupt)
    client = EpisodeClient()
    graph = managed_graph(specs, out / "logs", client, args.bond_timeout)
    rows = []
    current = None  # the episode being run: counted even when interrupted
    try:

        def tick() -> None:
            if stop["now"]:
                raise KeyboardInterrupt
            graph.poll()

        try:
            graph.start(args.graph_timeout)
        except LifecycleError as exc:
            raise AvgenError(f"the graph did not come up: {exc} (see {out / 'logs'})") from None
        if not client.spin_until(client.reset_client.service_is_ready, args.graph_timeout, tick):
            raise AvgenError(f"no /avgen/reset_episode service within {args.graph_timeout:.0f} s (see {out / 'logs'})")
        print(f"graph up (all active): {', '.join(s.name for s in specs)}", flush=True)
        for i, ep in enumerate(episodes):
            index = args.start + i
            current = {"index": index, "ep": ep, "start": time.monotonic()}
            # A node still restarting after a fault: wait for it, so that this goal has a graph.
            client.spin_until(graph.settled, args.graph_timeout, tick)
            current["start"] = time.monotonic()
            r = client.find_sound(args.split, index, args.episode_timeout, tick, goal_lost(graph))
            current = None
            rows.append({**r.row(), "scene_id": ep.scene_id, "sound_id": ep.sound_id})
            print(
                f"episode {r.episode_id}  {'success' if r.success else 'failure':7s}  SPL {r.spl:.2f}  "
                f"SNA {r.sna:.2f}  actions {r.num_actions:3d}  {r.reason}  ({r.wall_s:.1f} s)",
                flush=True,
            )
            if not args.no_pictures and r.trajectory_odom:
                from avgen_sim.navgraph import HEADING_YAW
                from avgen_sim.topdown import draw_episode
                from avgen_sim.world import SceneLibrary

                (out / "pictures").mkdir(exist_ok=True)
                draw_episode(
                    ep,
                    SceneLibrary(),
                    out / "pictures" / f"{r.episode_id.replace('/', '_')}.png",
                    f"{config.agent} through ROS: {r.episode_id} ({'success' if r.success else r.reason})",
                    trajectory_xy=odom_to_map(r.trajectory_odom, ep.start, HEADING_YAW[ep.start_heading]),
                )
    except KeyboardInterrupt:
        print("interrupted: stopping the graph", file=sys.stderr)
        if current is not None:  # the episode running at the interrupt is counted too
            ep = current["ep"]
            rows.append(
                {
                    **EpisodeResult(
                        f"{args.split}/{current['index']:04d}",
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        float("nan"),
                        0,
                        0,
                        "interrupted",
                        time.monotonic() - current["start"],
                    ).row(),
                    "scene_id": ep.scene_id,
                    "sound_id": ep.sound_id,
                }
            )
    finally:
        signal.signal(signal.SIGINT, previous)
        graph.stop()
        client.close()
    if rows:
        summary = summarise([{**r, "num_actions": r["num_actions"]} for r in rows])
        table = markdown(summary, f"{config.agent} ({Path(args.checkpoint).stem}) via ROS, {args.split}")
        print(table)
        (out / "summary.md").write_text(table + "\n")
        (out / "episodes.json").write_text(
            json.dumps({"summary": summary, "rows": rows, "restarts": graph.events}, indent=1)
        )
        print(
            f"results: {out}/episodes.json, {out}/summary.md"
            + ("" if args.no_pictures else f", pictures: {out}/pictures")
        )
    return 0 if not stop["now"] else 130


if __name__ == "__main__":
    raise SystemExit(main())
