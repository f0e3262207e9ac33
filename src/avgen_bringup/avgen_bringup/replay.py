"""Replay a recorded run through the perception and policy nodes (open loop: no sim, no planner).

  ros2 run avgen_bringup replay BAG --checkpoint av_gen --out runs/replay

Starts occupancy_node, acoustic_node and policy_node (``ros2 run``, parameter files from
avgen_bringup/config, ``--param NODE:NAME=VALUE`` overrides) and feeds them the bag's
/avgen/audio, /camera/depth/image_raw and /odom step by step: it publishes one step (with
/clock), waits for the occupancy and acoustic maps of that stamp, and - at every ``--every``-th
step - asks the policy for a waypoint with a DecisionRequest whose navigability mask comes from
the planner core on the current map (as planner_node computes it), then waits for the answer.
What gets no answer within 2 s is sent again (sensor QoS is best effort; the perception nodes
integrate a stamp once, so a repeat never changes a map).
Lock-step, so the maps and decisions do not depend on the machine's speed. AV-NAV checkpoints
answer every step with a low-level action instead.

Writes to --out: occupancy.{npy,png,yaml} (the final grid; png + yaml are a map_server map),
acoustic.{npy,png}, waypoints.jsonl (one decision per line: stamp, index, offsets, target in
odom, the decision pose, the mask) or actions.jsonl (AV-NAV), replay.png (the map with the
trajectory and the waypoints), summary.json and logs/<node>.log. A bag with several runs
(episodes) gets a folder run_NN/ of maps per run and fresh nodes for each.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from ament_index_python.packages import get_package_share_directory
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image

from avgen_bringup import replay_core as core
from avgen_bringup.lifecycle_manager import LifecycleError, LifecycleManager
from avgen_bringup.stack import parse_overrides
from avgen_bringup.supervisor import NodeSpec, Supervisor
from avgen_msgs.msg import AcousticGrid, BinauralAudio, DecisionRequest, DiscreteAction, EpisodeStatus, Waypoint
from avgen_perception.occupancy import OccupancyMap
from avgen_planner.planner import navigable_mask, waypoint_offset
from avgen_policy.checkpoint import load
from avgen_ros import convert, qos
from avgen_ros.executor import make_executor
from avgen_ros.spin import spin_until
from avgen_sim.cli import tool
from avgen_sim.errors import AvgenError

NODES = [("occupancy_node", "avgen_perception"), ("acoustic_node", "avgen_perception"), ("policy_node", "avgen_policy")]
TYPES = {
    "audio": "avgen_msgs/msg/BinauralAudio",
    "depth": "sensor_msgs/msg/Image",
    "odom": "nav_msgs/msg/Odometry",
    "episode": "avgen_msgs/msg/EpisodeStatus",
}
CLASSES = {"audio": BinauralAudio, "depth": Image, "odom": Odometry, "episode": EpisodeStatus}
log = logging.getLogger("avgen.replay")


class ReplayError(AvgenError):
    """The bag, the nodes or the options do not allow a replay; the message says why."""


@dataclass
class Recording:
    """The messages of the bag the replay needs, deserialised, in recorded order."""

    audio: list[BinauralAudio] = field(default_factory=list)
    depth: list[Image] = field(default_factory=list)
    odom: list[Odometry] = field(default_factory=list)
    episodes: list[tuple[float, str]] = field(default_factory=list)
    samples: dict[str, list[core.Sample]] = field(default_factory=lambda: {"audio": [], "depth": [], "odom": []})


def read_bag(path: Path, topics: dict[str, str]) -> Recording:
    """Read the audio, depth, odometry (and episode) messages of a bag through rosbags; a bag
    rosbags cannot open (no metadata.yaml, or an MCAP file without its summary: a recorder
    killed mid-write) is read as ``ros2 bag info`` reads it, up to its last complete chunk."""
    from rosbags.rosbag2 import Reader, ReaderError

    hint = f" (a bag whose recorder was killed needs `ros2 bag reindex {path}` first)"
    try:
        reader = Reader(path)
        reader.open()
    except FileNotFoundError:
        if not path.exists():
            raise ReplayError(f"bag '{path}' does not exist") from None
        return _read_unclosed(path, topics, hint, f"'{path}' has no metadata.yaml")
    except (ReaderError, OSError, KeyError, ValueError) as exc:
        return _read_unclosed(path, topics, hint, f"cannot read bag '{path}': {exc}")
    rec = Recording()
    try:
        wanted = _wanted(path, topics, {c.topic: c.msgtype for c in reader.connections})
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, received, data in reader.messages(conns):
            _add(rec, path, wanted[conn.topic], conn.topic, received, bytes(data))
    except ReaderError as exc:
        raise ReplayError(f"cannot read bag '{path}': {exc}{hint}") from None
    finally:
        reader.close()
    return _complete(rec, path, topics)


def _read_unclosed(path: Path, topics: dict[str, str], hint: str, why: str) -> Recording:
    """Through the workspace's bag reader (avgen_ros2cli's, which ``ros2 bag`` uses): every
    complete message of a killed recording, with its warning."""
    try:
        from avgen_ros2cli.api.bags import Bag, BagError
    except ImportError:  # a real ros2cli instead of the workspace's: say how to repair the bag
        raise ReplayError(f"{why}{hint}") from None
    rec = Recording()
    try:
        with Bag(path) as bag:
            for warning in bag.info.warnings:
                log.warning(warning)
            wanted = _wanted(path, topics, {t.name: t.type for t in bag.info.topics})
            for topic, received, data in bag.messages(list(wanted)):
                _add(rec, path, wanted[topic.name], topic.name, received, data)
    except BagError as exc:
        raise ReplayError(f"cannot read bag '{path}': {exc}{hint}") from None
    return _complete(rec, path, topics)


def _wanted(path: Path, topics: dict[str, str], types: dict[str, str]) -> dict[str, str]:
    """topic -> key of the topics to read, their types checked ({topic: type} of the bag)."""
    wanted = {}
    for key, topic in topics.items():
        if topic not in types:
            if key == "episode":
                continue
            have = ", ".join(sorted(types)) or "none"
            raise ReplayError(f"bag '{path}' has no {topic} ({TYPES[key]}); its topics: {have}")
        if types[topic] != TYPES[key]:
            raise ReplayError(f"{topic} in bag '{path}' is a {types[topic]}, expected {TYPES[key]}")
        wanted[topic] = key
    return wanted


def _add(rec: Recording, path: Path, key: str, topic: str, received: int, data: bytes) -> None:
    try:
        msg = deserialize_message(data, CLASSES[key])
    except Exception as exc:  # rclpy raises a bare RuntimeError / ValueError / TypeError for bad CDR
        raise ReplayError(
            f"bag '{path}': a {topic} message cannot be decoded as {TYPES[key]} "
            f"({str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__})"
        ) from None
    stamp = convert.seconds(msg.header.stamp)
    if key == "episode":
        rec.episodes.append((stamp, msg.episode_id))
        return
    getattr(rec, key).append(msg)
    rec.samples[key].append(core.Sample(stamp, int(received)))


def _complete(rec: Recording, path: Path, topics: dict[str, str]) -> Recording:
    for key in ("audio", "depth", "odom"):
        if not getattr(rec, key):
            raise ReplayError(f"bag '{path}' has no {topics[key]} messages")
    return rec


def check_formats(rec: Recording, params: dict[str, dict]) -> None:
    """Refuse a bag the nodes would only warn about and drop, message after message."""
    rate = int(params["acoustic_node"].get("sample_rate", 16000))
    a = rec.audio[0]
    if a.channels != 2 or a.sample_rate != rate:
        raise ReplayError(
            f"the bag's audio is {a.channels} channel(s) at {a.sample_rate} Hz; the nodes need 2 channels "
            f"(binaural) at {rate} Hz"
        )
    w = int(params["occupancy_node"].get("camera.width", 128))
    h = int(params["occupancy_node"].get("camera.height", 128))
    d = rec.depth[0]
    if (d.height, d.width) != (h, w) or d.encoding not in ("32FC1", "16UC1"):
        raise ReplayError(
            f"the bag's depth images are {d.width}x{d.height} {d.encoding}; occupancy_node expects {w}x{h} "
            "32FC1 (metres) or 16UC1 (millimetres) - see 'Bags from a robot' in the README"
        )


class Driver:
    """The replay's own node: publishes the recorded steps, collects the maps and the decisions."""

    def __init__(self, waypoints: bool) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("avgen_replay", context=self.context)
        self.executor = make_executor(context=self.context)
        self.executor.add_node(self.node)
        n = self.node
        self.waypoints = waypoints
        self.pub_clock = n.create_publisher(Clock, "/clock", qos.CLOCK)
        self.pub_audio = n.create_publisher(BinauralAudio, "/avgen/audio", qos.SENSOR)
        self.pub_depth = n.create_publisher(Image, "/camera/depth/image_raw", qos.SENSOR)
        self.pub_odom = n.create_publisher(Odometry, "/odom", qos.SENSOR)
        self.pub_request = n.create_publisher(DecisionRequest, "/avgen/decision_request", qos.COMMAND)
        self.grids: dict[float, OccupancyGrid] = {}
        self.acoustic: dict[float, AcousticGrid] = {}
        self.answers: dict[int, Waypoint] = {}
        self.actions: dict[float, DiscreteAction] = {}
        n.create_subscription(OccupancyGrid, "/avgen/occupancy", self._on_grid, qos.MAP)
        n.create_subscription(AcousticGrid, "/avgen/acoustic_map", self._on_acoustic, qos.MAP)
        if waypoints:
            n.create_subscription(Waypoint, "/avgen/waypoint", self._on_waypoint, qos.COMMAND)
        else:
            n.create_subscription(DiscreteAction, "/avgen/action", self._on_action, qos.COMMAND)

    def _on_grid(self, msg: OccupancyGrid) -> None:
        self.grids[convert.seconds(msg.header.stamp)] = msg

    def _on_acoustic(self, msg: AcousticGrid) -> None:
        self.acoustic[convert.seconds(msg.header.stamp)] = msg

    def _on_waypoint(self, msg: Waypoint) -> None:
        self.answers[msg.request_id] = msg

    def _on_action(self, msg: DiscreteAction) -> None:
        self.actions[convert.seconds(msg.header.stamp)] = msg

    def spin_until(self, condition: Callable[[], bool], timeout: float, tick: Callable[[], None]) -> bool:
        return spin_until(self.executor, condition, timeout, tick, step=0.02)

    def graph_ready(self, nodes: list[str]) -> list[str]:
        """What the replay still waits for before its first message (empty when ready): its
        publishers are volatile, so each must have matched every subscription that the (active)
        ``nodes`` declare on its topic, as the graph shows them; and the nodes' outputs must have
        publishers. Nothing here counts subscribers by hand."""
        mine = [self.pub_audio, self.pub_depth, self.pub_odom] + ([self.pub_request] if self.waypoints else [])
        expected = dict.fromkeys((p.topic_name for p in mine), 0)
        missing = []
        for name in nodes:
            try:
                subs = {t for t, _ in self.node.get_subscriber_names_and_types_by_node(name, "/")}
            except Exception:  # not discovered yet (rclpy's NodeNameNonExistentError)
                subs = set()
            if not subs:
                missing.append(f"the subscriptions of {name}")
            for topic in subs & set(expected):
                expected[topic] += 1
        for pub in mine:
            short = expected[pub.topic_name] - pub.get_subscription_count()
            if short > 0:
                missing.append(f"{short} subscriber(s) of {pub.topic_name}")
        outputs = ["/avgen/occupancy", "/avgen/acoustic_map", "/avgen/waypoint" if self.waypoints else "/avgen/action"]
        missing += [f"a publisher of {t}" for t in outputs if self.node.count_publishers(t) < 1]
        return missing

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def restamped(msg, t: float):
    """The message with header.stamp set to the step's stamp (a no-op for the simulator's bags)."""
    if abs(convert.seconds(msg.header.stamp) - t) > 1e-9:
        msg.header.stamp = convert.stamp(t)
    return msg


RESEND_S = 2.0  # wall seconds without an answer before a step or a request is sent again


def resending(
    driver: Driver,
    send: Callable[[int], None],
    done: Callable[[], bool],
    timeout: float,
    tick: Callable[[], None],
    what: str,
) -> bool:
    """``send(attempt)``, again every RESEND_S wall seconds until ``done()``; False after ``timeout``."""
    deadline = time.monotonic() + timeout
    attempt = 0
    while True:
        send(attempt)
        left = deadline - time.monotonic()
        if driver.spin_until(done, max(0.0, min(RESEND_S, left)), tick):
            return True
        if time.monotonic() >= deadline:
            return False
        attempt += 1
        log.warning(f"{what}: no answer after {attempt * RESEND_S:.0f} s, sending it again")


@dataclass
class RunResult:
    grid: OccupancyGrid | None
    acoustic: AcousticGrid | None
    poses: np.ndarray
    decisions: list[dict]


def replay_run(
    driver: Driver,
    rec: Recording,
    steps: list[core.Step],
    run_index: int,
    every: int,
    planner_cfg,
    step_timeout: float,
    tick: Callable[[], None],
    first_request_id: int,
) -> RunResult:
    """Feed one run step by step; returns its final maps, poses and decisions."""
    decide = set(core.decision_steps(len(steps), every))
    poses, decisions = [], []
    request_id = first_request_id
    for k, step in enumerate(steps):
        t = step.stamp
        odom = restamped(rec.odom[step.odom], t)
        depth = restamped(rec.depth[step.depth], t)
        audio = restamped(rec.audio[step.audio], t)
        pose = convert.odom_to_pose(odom)
        poses.append(pose)

        def send(_attempt: int = 0, odom=odom, depth=depth, audio=audio, t=t) -> None:
            # Sensor QoS is best effort, and a node's first messages right after discovery can be
            # lost; the nodes integrate a stamp once and answer a repeat with the map again, so
            # resending the whole step is safe.
            driver.pub_clock.publish(Clock(clock=convert.stamp(t)))
            driver.pub_odom.publish(odom)
            driver.pub_depth.publish(depth)
            driver.pub_audio.publish(audio)

        def arrived(t: float = t) -> bool:
            maps = t in driver.grids and t in driver.acoustic
            return maps and (driver.waypoints or t in driver.actions)

        if not resending(driver, send, arrived, step_timeout, tick, f"step at t={t:.3f}"):
            raise ReplayError(f"the nodes did not answer the step at t={t:.3f} within {step_timeout:.0f} s (see logs/)")
        if not driver.waypoints:
            act = driver.actions[t]
            decisions.append({"run": run_index, "step": k, "stamp": t, "action": int(act.action), "pose": list(pose)})
            continue
        if k not in decide:
            continue
        grid = driver.grids[t]
        origin = (grid.info.origin.position.x, grid.info.origin.position.y)
        occupancy = OccupancyMap.from_grid_values(convert.msg_to_occupancy(grid), grid.info.resolution, origin)
        mask = navigable_mask(occupancy, tuple(pose), planner_cfg)
        req = DecisionRequest(
            request_id=request_id,
            reason=DecisionRequest.REASON_EPISODE_START if k == 0 else DecisionRequest.REASON_MAX_ACTIONS,
        )
        req.header.stamp, req.header.frame_id = convert.stamp(t), "odom"
        req.navigable = [bool(v) for v in mask]

        def ask(attempt: int, req=req, send=send) -> None:
            if attempt:  # the policy decides on the audio, odometry and maps of the stamp: it may lack one
                send()
                req.reason = DecisionRequest.REASON_RETRY
            driver.pub_request.publish(req)

        def answered(rid: int = request_id) -> bool:
            return rid in driver.answers

        if not resending(driver, ask, answered, step_timeout, tick, f"decision request at t={t:.3f}"):
            raise ReplayError(f"policy_node did not answer the decision at t={t:.3f} within {step_timeout:.0f} s")
        wp = driver.answers[request_id]
        decisions.append(
            core.waypoint_record(
                run_index,
                k,
                t,
                request_id,
                wp.index,
                waypoint_offset(int(wp.index)),
                (wp.target.x, wp.target.y),
                pose,
                mask,
            )
        )
        request_id += 1
    last = steps[-1].stamp if steps else None
    return RunResult(driver.grids.get(last), driver.acoustic.get(last), np.array(poses).reshape(-1, 3), decisions)


def save_run(folder: Path, result: RunResult, title: str, pictures: bool) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    if result.grid is not None:
        g = result.grid
        origin = (g.info.origin.position.x, g.info.origin.position.y)
        values = convert.msg_to_occupancy(g)
        core.save_occupancy(folder, "occupancy", values, g.info.resolution, origin)
        if pictures:
            core.draw_replay(
                folder / "replay.png", values, g.info.resolution, origin, result.poses, result.decisions, title
            )
    if result.acoustic is not None:
        a = result.acoustic
        origin = (a.info.origin.position.x, a.info.origin.position.y)
        if pictures:
            core.save_acoustic(folder, "acoustic", convert.msg_to_acoustic(a), a.info.resolution, origin)
        else:
            np.save(folder / "acoustic.npy", convert.msg_to_acoustic(a))


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_bringup replay", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("bag", help="rosbag2 bag folder (MCAP or sqlite3) with audio, depth and odometry")
    p.add_argument("--checkpoint", default="av_gen", help="checkpoint file or shipped model (default av_gen)")
    p.add_argument("--out", help="output folder (default runs/replay-<time>)")
    p.add_argument("--every", type=int, default=1, help="ask for a decision every K steps (default 1)")
    p.add_argument("--max-steps", type=int, default=0, help="replay at most this many steps per run (0: all)")
    p.add_argument("--sync-tolerance", type=float, default=0.05, help="s between a step's audio and its depth / odom")
    p.add_argument("--step-timeout", type=float, default=30.0, help="wall seconds the nodes may take for one step")
    p.add_argument("--graph-timeout", type=float, default=90.0, help="wall seconds for the nodes to come up")
    p.add_argument("--audio-topic", default="/avgen/audio")
    p.add_argument("--depth-topic", default="/camera/depth/image_raw")
    p.add_argument("--odom-topic", default="/odom")
    p.add_argument("--no-pictures", action="store_true")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NODE:NAME=VALUE",
        help="override a node parameter (repeatable), e.g. occupancy_node:map.max_depth=4.0; "
        "planner_node:planner.* sets the navigability mask's planner",
    )
    args = p.parse_args(argv)
    if args.every < 1:
        raise ReplayError(f"--every must be at least 1, got {args.every}")
    overrides = parse_overrides(args.param)
    if "sim_node" in overrides:
        raise ReplayError("--param sim_node:...: the replay runs no simulator")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    _, config = load(args.checkpoint)  # a clear error now rather than a crashing policy node later
    waypoints = config.agent != "av_nav"
    config_dir = Path(get_package_share_directory("avgen_bringup")) / "config"
    params = {n: core.node_parameters(config_dir, n, overrides.get(n)) for n, _ in [*NODES, ("planner_node", "")]}
    planner_cfg = core.planner_config(params["planner_node"])
    bag = Path(args.bag)
    topics = {"audio": args.audio_topic, "depth": args.depth_topic, "odom": args.odom_topic}
    topics["episode"] = "/avgen/episode"
    rec = read_bag(bag, topics)
    check_formats(rec, params)
    poses = [convert.odom_to_pose(m) for m in rec.odom]
    plan = core.plan_steps(
        rec.samples["audio"],
        rec.samples["depth"],
        rec.samples["odom"],
        poses,
        rec.episodes,
        args.sync_tolerance,
        float(params["occupancy_node"].get("sync.max_jump", 2.0)),
    )
    if not plan.steps:
        raise ReplayError(
            f"no step in bag '{bag}': no audio block has depth and odometry within {args.sync_tolerance} s of its stamp"
        )
    runs = [r[: args.max_steps] if args.max_steps > 0 else r for r in plan.runs]
    out = Path(args.out or f"runs/replay-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"replay of {bag}: {sum(len(r) for r in runs)} steps in {len(runs)} run(s) "
        f"({plan.unmatched} audio blocks without depth / odometry, {plan.duplicates} repeated steps skipped)",
        flush=True,
    )
    stop = {"now": False}
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.__setitem__("now", True))
    started = time.monotonic()
    decisions: list[dict] = []
    request_id = 1
    try:
        for i, steps in enumerate(runs):
            specs = []
            for name, package in NODES:
                node_params = {"autostart": "false", **overrides.get(name, {})}
                if name == "policy_node":
                    node_params.setdefault("checkpoint", args.checkpoint)
                specs.append(NodeSpec(name, package, name, str(config_dir / f"{name}.yaml"), node_params))
            supervisor = Supervisor(specs, out / "logs", max_restarts=0)
            driver = Driver(waypoints)
            names = [s.name for s in specs]
            manager = LifecycleManager(driver.node, names, lambda c, t, d=driver: d.spin_until(c, t, lambda: None))
            try:
                supervisor.start()

                def tick(supervisor: Supervisor = supervisor) -> None:
                    if stop["now"]:
                        raise KeyboardInterrupt
                    events = supervisor.poll()
                    if events:
                        raise ReplayError(f"{events[0]} (see {out / 'logs'})")

                try:
                    manager.startup(args.graph_timeout)  # configure all, then activate all
                except LifecycleError as exc:
                    raise ReplayError(f"the nodes did not come up: {exc} (see {out / 'logs'})") from None
                if not driver.spin_until(lambda d=driver, n=names: not d.graph_ready(n), args.graph_timeout, tick):
                    raise ReplayError(
                        f"the nodes did not come up within {args.graph_timeout:.0f} s: missing "
                        f"{', '.join(driver.graph_ready(names))} (see {out / 'logs'})"
                    )
                result = replay_run(driver, rec, steps, i, args.every, planner_cfg, args.step_timeout, tick, request_id)
                request_id += len(result.decisions)
            finally:
                driver.close()
                supervisor.stop()
            decisions += result.decisions
            folder = out if len(runs) == 1 else out / f"run_{i:02d}"
            title = f"{config.agent} replay of {bag.name}" + (f", run {i}" if len(runs) > 1 else "")
            save_run(folder, result, title, not args.no_pictures)
            what = "waypoints" if waypoints else "actions"
            print(f"run {i}: {len(steps)} steps, {len(result.decisions)} {what}", flush=True)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        return 130
    finally:
        signal.signal(signal.SIGINT, previous)
    name = "waypoints.jsonl" if waypoints else "actions.jsonl"
    core.write_jsonl(out / name, decisions)
    summary = {
        "bag": str(bag),
        "checkpoint": str(args.checkpoint),
        "agent": config.agent,
        "runs": len(runs),
        "steps": sum(len(r) for r in runs),
        "decisions": len(decisions),
        "every": args.every,
        "unmatched_audio": plan.unmatched,
        "repeated_steps": plan.duplicates,
        "wall_s": round(time.monotonic() - started, 2),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"results: {out}/{name}, {out}/summary.json, maps and pictures in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
