"""Time the closed loop through DDS: all five nodes as processes, as ``stack`` runs them.

  ros2 run avgen_bringup benchmark --checkpoint av_wan --episodes 4

A warm-up episode (seeded random, until the loop answers its first step) comes first and is not
timed. Prints JSON: ``loop_steps_per_second`` (steady state, low-level steps per wall second between
consecutive steps), ``episode_steps_per_second`` (steps / episode wall time, resets included),
``p99_latency_ms`` (from the last observation message of a step to the action that answers it,
as ``observation_to_action``), ``stages`` (count, mean, p50, p99, max per stage of the loop, see
:mod:`avgen_bringup.timing`) and ``cpu_ms_per_step`` (the CPU time each node's process spent per
timed step, its middleware threads included, and the benchmark's own observer and client);
``executor`` names the rclpy executor all of them spin (``AVGEN_EXECUTOR``, see
:mod:`avgen_ros.executor`).

An observer records when each message arrives; it subscribes without deserialising (the stamp is
read from the CDR header) and without QoS event handlers, so it adds little load.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import Image

from avgen_bringup.episodes import EpisodeClient
from avgen_bringup.lifecycle_manager import LifecycleError
from avgen_bringup.memory import tree_cpu_seconds
from avgen_bringup.stack import managed_graph, node_specs, parse_overrides
from avgen_bringup.timing import STAGES, stage_latencies, steps_per_second
from avgen_msgs.msg import AcousticGrid, BinauralAudio, DecisionRequest, DiscreteAction, Waypoint
from avgen_msgs.srv import ResetEpisode
from avgen_policy.checkpoint import load
from avgen_ros import qos
from avgen_ros.endpoints import drop_event_handlers, no_subscription_events
from avgen_ros.executor import executor_name
from avgen_sim import kernels, machine
from avgen_sim.cli import tool
from avgen_sim.episodes import EPISODE_SPLITS
from avgen_sim.errors import AvgenError

TOPICS = {
    "/avgen/audio": (BinauralAudio, qos.SENSOR),
    "/camera/depth/image_raw": (Image, qos.SENSOR),
    "/odom": (Odometry, qos.SENSOR),
    "/avgen/occupancy": (OccupancyGrid, qos.MAP),
    "/avgen/acoustic_map": (AcousticGrid, qos.MAP),
    "/avgen/decision_request": (DecisionRequest, qos.COMMAND),
    "/avgen/waypoint": (Waypoint, qos.COMMAND),
    "/avgen/action": (DiscreteAction, qos.COMMAND),
}


def header_stamp(raw: bytes) -> float:
    """The header stamp of a serialised message whose first field is std_msgs/Header: after the
    4-byte CDR encapsulation, int32 sec and uint32 nanosec (little or big endian per the
    encapsulation's second byte)."""
    if len(raw) < 12:
        raise ValueError(f"serialised message too short for a header ({len(raw)} bytes)")
    endian = "<" if raw[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(endian + "iI", raw, 4)
    return round(sec + nanosec * 1e-9, 6)


class Observer:
    """First arrival time of each (topic, stamp)."""

    def __init__(self, client: EpisodeClient) -> None:
        self.arrivals: dict[str, dict[float, float]] = {t: {} for t in TOPICS}
        self.recording = False
        for topic, (msg_type, profile) in TOPICS.items():
            client.node.create_subscription(
                msg_type, topic, self._callback(topic), profile, raw=True, event_callbacks=no_subscription_events()
            )

    def _callback(self, topic: str):
        seen = self.arrivals[topic]

        def on_message(raw: bytes) -> None:
            now = time.perf_counter()
            if self.recording:
                seen.setdefault(header_stamp(raw), now)

        return on_message


def warm_up(client: EpisodeClient, observer: Observer, timeout: float, tick=None) -> bool:
    """One seeded random episode until the loop has answered its first step. The very first
    messages after discovery can miss a reader that the publisher has not matched yet and come
    again only with the sim's re-publication a second later: a start-up cost, not the loop's.
    Returns whether the loop answered in time; the timed episodes start fresh after it."""
    observer.recording = True
    future = client.reset_client.call_async(ResetEpisode.Request(mode=ResetEpisode.Request.MODE_RANDOM, seed=1))
    ok = client.spin_until(future.done, timeout, tick) and future.result().success
    ok = ok and client.spin_until(lambda: bool(observer.arrivals["/avgen/action"]), timeout, tick)
    observer.recording = False
    for seen in observer.arrivals.values():
        seen.clear()
    return ok


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_bringup benchmark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--checkpoint", default="av_gen", help="checkpoint file or shipped model (default av_gen)")
    p.add_argument("--episodes", type=int, default=4, help="episodes to time (default 4)")
    p.add_argument("--split", default="test_unheard", choices=sorted(EPISODE_SPLITS))
    p.add_argument("--start", type=int, default=0, help="index of the first episode (default 0)")
    p.add_argument("--max-steps", type=int, default=200, help="step limit per episode (default 200)")
    p.add_argument("--out", help="folder for the node logs (default runs/benchmark-<time>)")
    p.add_argument(
        "--param", action="append", default=[], metavar="NODE:NAME=VALUE", help="override a node parameter (repeatable)"
    )
    p.add_argument("--json", help="also write the JSON here")
    kernels.add_argument(p, "run the nodes on")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    if args.episodes < 1:
        raise AvgenError("--episodes must be at least 1")
    out = Path(args.out or f"runs/benchmark-{time.strftime('%Y%m%d-%H%M%S')}")
    result = measure(args, "compiled" if args.kernels == "both" else args.kernels, out)
    if args.kernels == "both":
        # the reference run in a process of its own: a fresh ROS context and fresh nodes
        with tempfile.TemporaryDirectory() as tmp:
            given = list(argv if argv is not None else sys.argv[1:])
            for flag in ("--kernels", "--json", "--out"):
                given = _without(given, flag)
            again = [*given, "--kernels", "reference", "--json", f"{tmp}/r.json", "--out", str(out / "reference")]
            done = subprocess.run([sys.executable, "-m", "avgen_bringup.benchmark", *again], stdout=subprocess.DEVNULL)
            if done.returncode != 0:
                raise AvgenError("the reference-path run of the benchmark failed (its errors are above)")
            ref = json.loads(Path(f"{tmp}/r.json").read_text())
        keep = (
            "loop_steps_per_second",
            "episode_steps_per_second",
            "p99_latency_ms",
            "p50_latency_ms",
            "cpu_ms_per_step",
            "episodes",
        )
        result["reference"] = {k: ref[k] for k in keep}
        result["speedup"] = {
            "loop_steps_per_second": _ratio(result["loop_steps_per_second"], ref["loop_steps_per_second"]),
            "episode_steps_per_second": _ratio(result["episode_steps_per_second"], ref["episode_steps_per_second"]),
            "p99_latency_ms": _ratio(ref["p99_latency_ms"], result["p99_latency_ms"]),
        }
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


def _without(argv: list[str], flag: str) -> list[str]:
    """``argv`` without ``flag`` and its value (either ``--flag V`` or ``--flag=V``)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == flag:
            skip = True
        elif not a.startswith(flag + "="):
            out.append(a)
    return out


def _ratio(a: float | None, b: float | None) -> float | None:
    return round(a / b, 2) if a and b else None


BENCHMARK_PROCESS = "benchmark (observer, client)"


def _cpu(supervisor) -> dict[str, tuple[int | None, float]]:
    """(pid, CPU seconds) of each node's process tree and of this process."""
    out = {}
    for name in supervisor.procs:
        pid = supervisor.pid(name)
        out[name] = (pid, tree_cpu_seconds(pid) if pid is not None else 0.0)
    out[BENCHMARK_PROCESS] = (os.getpid(), time.process_time())
    return out


def _cpu_per_step(before: dict, after: dict, steps: int) -> dict[str, float | None]:
    """CPU ms per step per process between two :func:`_cpu` snapshots; None for a node that was
    restarted (or not running) in between, whose count would be wrong; ``all`` sums the rest."""
    out: dict[str, float | None] = {}
    for name, (pid, t0) in before.items():
        pid1, t1 = after.get(name, (None, 0.0))
        out[name] = round(1000.0 * (t1 - t0) / steps, 2) if pid is not None and pid == pid1 and steps else None
    out["all"] = round(sum(v for v in out.values() if v is not None), 2)
    return out


def measure(args: argparse.Namespace, kernel_mode: str, out: Path) -> dict:
    """One timed run of the five node processes, their kernels set to ``kernel_mode``, logs in ``out``."""
    os.environ[kernels.ENV_VAR] = kernel_mode  # the nodes inherit this process's environment
    overrides = parse_overrides([*args.param, f"sim_node:sim.max_steps={args.max_steps}"])
    _, config = load(args.checkpoint)
    waypoints = config.agent != "av_nav"
    config_dir = Path(get_package_share_directory("avgen_bringup")) / "config"
    client = EpisodeClient("avgen_benchmark")
    graph = managed_graph(node_specs(args.checkpoint, config_dir, waypoints, overrides), out / "logs", client, 10.0)
    try:
        observer = Observer(client)
        drop_event_handlers(client.node)  # the observer's process shares the two cores: it must cost little
        try:
            graph.start(90.0)
        except LifecycleError as exc:
            raise AvgenError(f"the graph did not come up: {exc} (see {out / 'logs'})") from None
        if not client.spin_until(client.reset_client.service_is_ready, 30.0, graph.poll):
            raise AvgenError(f"no /avgen/reset_episode service within 30 s (see {out / 'logs'})")
        if not warm_up(client, observer, 30.0, graph.poll):
            print("warm-up: the loop did not answer a first step within 30 s; timing anyway", file=sys.stderr)
        observer.recording = True
        cpu_before = _cpu(graph.supervisor)
        steps, wall, rows = 0, 0.0, []
        for i in range(args.episodes):
            r = client.run_episode(args.split, args.start + i, 300.0, graph.poll)
            steps += r.num_actions
            wall += r.wall_s
            rows.append(
                {"episode_id": r.episode_id, "steps": r.num_actions, "wall_s": round(r.wall_s, 3), "reason": r.reason}
            )
            print(f"episode {r.episode_id}: {r.num_actions} steps in {r.wall_s:.2f} s ({r.reason})", file=sys.stderr)
        observer.recording = False
        cpu_after = _cpu(graph.supervisor)
    finally:
        graph.stop()
        client.close()
    # An observation is complete when its last message arrived.
    obs = {}
    for topic in ("/avgen/audio", "/camera/depth/image_raw", "/odom"):
        for t, a in observer.arrivals[topic].items():
            obs[t] = max(obs.get(t, a), a)
    stages = stage_latencies(observer.arrivals)
    if not waypoints:
        for name in ("maps_to_decision_request", "decision_request_to_waypoint", "waypoint_to_action"):
            stages.pop(name, None)
    result = {
        "benchmark": "closed_loop_dds",
        "agent": config.agent,
        "checkpoint": str(args.checkpoint),
        "nodes": list(graph.supervisor.procs),
        "episodes": rows,
        "steps": steps,
        "loop_steps_per_second": round(steps_per_second(obs), 2),
        "episode_steps_per_second": round(steps / wall, 2) if wall > 0 else 0.0,
        "p99_latency_ms": stages["observation_to_action"].get("p99_ms"),
        "p50_latency_ms": stages["observation_to_action"].get("p50_ms"),
        "stages": stages,
        "stage_definitions": {k: {"from": list(v[0]), "to": v[1]} for k, v in STAGES.items() if k in stages},
        "cpu_ms_per_step": _cpu_per_step(cpu_before, cpu_after, steps),
        "restarts": graph.events,
        "kernels": kernel_mode,
        "executor": executor_name(),  # AVGEN_EXECUTOR: what the nodes and the observer spin
        "machine": machine.describe(),
    }
    return result


if __name__ == "__main__":
    raise SystemExit(main())
