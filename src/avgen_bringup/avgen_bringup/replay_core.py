"""Open-loop replay of a recorded run, ROS-free: which recorded messages make a step, where a new
run (episode) starts, which steps get a decision, and the files the replay writes.

A step is one audio block (1 s): the depth image and the odometry nearest to the block's stamp
(within ``tolerance``; among equal stamps the one received closest in time) join it and are
restamped with the audio's stamp, because the policy node decides on audio, odometry and maps of
one exact stamp. The simulator's messages of a step share a stamp already; a robot's camera and
odometry run at their own rates, and the nearest sample within the tolerance stands for the step.

Runs. A new run (fresh maps, fresh GRU state) starts where the recorded ``/avgen/episode`` names a
new episode, where time goes backwards, or where the odometry jumps by more than ``max_jump``
metres, as the perception nodes decide. A stamp seen again within a run (the simulator publishing
a step again after a lost action) is a duplicate: replayed once.
"""

from __future__ import annotations

import bisect
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from avgen_common.config import from_dict, load_yaml
from avgen_planner.planner import STOP_INDEX, PlannerConfig

UNKNOWN_SHADE = 205  # map_server's "unknown" grey in a trinary map image


@dataclass(frozen=True)
class Sample:
    """One recorded message: its header stamp [s] and the bag's receive time [ns]."""

    stamp: float
    received: int


@dataclass(frozen=True)
class Step:
    stamp: float  # the audio block's stamp [s], also given to the depth and odometry of the step
    audio: int  # indices into the recorded streams
    depth: int
    odom: int


@dataclass
class Plan:
    runs: list[list[Step]] = field(default_factory=list)
    unmatched: int = 0  # audio blocks without depth or odometry within the tolerance
    duplicates: int = 0  # steps recorded again with the same stamp (replayed once)

    @property
    def steps(self) -> int:
        return sum(len(r) for r in self.runs)


def _nearest(stream: Sequence[Sample], order: list[int], stamps: list[float], at: Sample, tolerance: float) -> int:
    """Index of the sample of ``stream`` whose stamp is within ``tolerance`` of ``at.stamp`` and
    whose receive time is nearest to ``at``'s; -1 when none."""
    lo = bisect.bisect_left(stamps, at.stamp - tolerance)
    hi = bisect.bisect_right(stamps, at.stamp + tolerance)
    best, best_key = -1, None
    for j in order[lo:hi]:
        s = stream[j]
        key = (abs(s.received - at.received), abs(s.stamp - at.stamp))
        if best_key is None or key < best_key:
            best, best_key = j, key
    return best


def plan_steps(
    audio: Sequence[Sample],
    depth: Sequence[Sample],
    odom: Sequence[Sample],
    poses: Sequence[Sequence[float]],
    episodes: Sequence[tuple[float, str]] = (),
    tolerance: float = 0.05,
    max_jump: float = 2.0,
) -> Plan:
    """Steps in recorded order, split into runs (see the module docstring).

    ``poses[i]`` is the (x, y, yaw) of ``odom[i]``; ``episodes`` the (stamp, episode_id) of the
    recorded EpisodeStatus messages, if any."""
    sorted_idx = {}
    for name, stream in (("depth", depth), ("odom", odom)):
        order = sorted(range(len(stream)), key=lambda i, s=stream: s[i].stamp)
        sorted_idx[name] = (order, [stream[i].stamp for i in order])
    ep_stamps = sorted(episodes)
    ep_keys = [s for s, _ in ep_stamps]

    def episode_at(t: float) -> str | None:
        i = bisect.bisect_right(ep_keys, t + 1e-9) - 1
        return ep_stamps[i][1] if i >= 0 else None

    plan = Plan()
    run: list[Step] = []
    seen: set[float] = set()
    last: Step | None = None
    last_episode = None
    for i in sorted(range(len(audio)), key=lambda k: audio[k].received):
        a = audio[i]
        d = _nearest(depth, *sorted_idx["depth"], a, tolerance)
        o = _nearest(odom, *sorted_idx["odom"], a, tolerance)
        if d < 0 or o < 0:
            plan.unmatched += 1
            continue
        step = Step(a.stamp, i, d, o)
        episode = episode_at(a.stamp)
        new_run = last is None
        if last is not None:
            jump = float(np.hypot(poses[o][0] - poses[last.odom][0], poses[o][1] - poses[last.odom][1]))
            new_run = a.stamp < last.stamp - tolerance or jump > max_jump or episode != last_episode
        if new_run and run:
            plan.runs.append(run)
            run, seen = [], set()
        key = round(a.stamp, 6)
        if key in seen:
            plan.duplicates += 1
            continue
        seen.add(key)
        run.append(step)
        last, last_episode = step, episode
    if run:
        plan.runs.append(run)
    return plan


def decision_steps(n: int, every: int) -> list[int]:
    """Indices of the steps of a run that get a decision request: 0, every, 2 * every, ..."""
    if every < 1:
        raise ValueError(f"--every must be at least 1, got {every}")
    return list(range(0, n, every))


def mask_string(mask: Sequence[bool]) -> str:
    """The 81 navigability flags as a row-major string of 0 / 1 (index = row * 9 + col)."""
    return "".join("1" if bool(v) else "0" for v in mask)


def waypoint_record(
    run: int,
    step: int,
    stamp: float,
    request_id: int,
    index: int,
    offset: tuple[int, int],
    target: tuple[float, float],
    pose: Sequence[float],
    mask: Sequence[bool],
) -> dict:
    """One line of waypoints.jsonl."""
    return {
        "run": run,
        "step": step,
        "stamp": stamp,
        "request_id": request_id,
        "index": int(index),
        "offset_forward": int(offset[0]),
        "offset_left": int(offset[1]),
        "stop": int(index) == STOP_INDEX,
        "target": [float(target[0]), float(target[1])],
        "pose": [float(v) for v in pose],
        "navigable": mask_string(mask),
        "frame_id": "odom",
    }


def write_jsonl(path: Path, records: Sequence[dict]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def parse_value(text: str):
    """A ``--param`` value as ROS reads one (YAML scalar or list)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def node_parameters(config_dir: Path, node: str, overrides: dict[str, str] | None = None) -> dict:
    """A node's ``ros__parameters`` from its parameter file, with ``--param`` overrides, flattened."""
    doc = load_yaml(config_dir / f"{node}.yaml")
    params = ((doc.get(node) or {}).get("ros__parameters")) or {}
    flat: dict = {}

    def walk(prefix: str, value) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else k, v)
        else:
            flat[prefix] = value

    walk("", params)
    for key, value in (overrides or {}).items():
        flat[key] = parse_value(value)
    return flat


def planner_config(params: dict) -> PlannerConfig:
    """The PlannerConfig of planner_node's flattened parameters (its ``planner.*``)."""
    values = {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith("planner.")}
    return from_dict(PlannerConfig, values, "planner")


# -- outputs -----------------------------------------------------------------------------------
def occupancy_image(values: np.ndarray) -> np.ndarray:
    """uint8 map_server image of an occupancy grid: white free, black occupied, 205 unknown; row 0
    is the top (largest y), as map_server images."""
    values = np.asarray(values)
    img = np.full(values.shape, UNKNOWN_SHADE, dtype=np.uint8)
    known = values >= 0
    img[known] = np.rint(255.0 * (1.0 - values[known].astype(np.float64) / 100.0)).astype(np.uint8)
    return img[::-1]


def save_occupancy(folder: Path, stem: str, values: np.ndarray, resolution: float, origin: Sequence[float]) -> None:
    """``<stem>.npy`` (int8 as OccupancyGrid), ``<stem>.png`` + ``<stem>.yaml`` (a map_server map)."""
    from PIL import Image

    np.save(folder / f"{stem}.npy", np.asarray(values, dtype=np.int8))
    Image.fromarray(occupancy_image(values), mode="L").save(folder / f"{stem}.png")
    meta = {
        "image": f"{stem}.png",
        "mode": "trinary",
        "resolution": float(f"{resolution:.6g}"),  # the message's float32, printed as it was meant
        "origin": [float(origin[0]), float(origin[1]), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    (folder / f"{stem}.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def save_acoustic(folder: Path, stem: str, values: np.ndarray, resolution: float, origin: Sequence[float]) -> None:
    """``<stem>.npy`` (float32, NaN = never visited) and a colour picture ``<stem>.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = np.asarray(values, dtype=np.float32)
    np.save(folder / f"{stem}.npy", values)
    n, m = values.shape
    extent = (origin[0], origin[0] + m * resolution, origin[1], origin[1] + n * resolution)
    fig, ax = plt.subplots(figsize=(5, 5))
    shown = np.ma.masked_invalid(values)
    im = ax.imshow(shown, origin="lower", extent=extent, cmap="magma")
    visited = np.argwhere(np.isfinite(values))
    if len(visited):  # zoom on the visited cells
        (r0, c0), (r1, c1) = visited.min(0), visited.max(0)
        pad = 3
        ax.set_xlim(origin[0] + (c0 - pad) * resolution, origin[0] + (c1 + 1 + pad) * resolution)
        ax.set_ylim(origin[1] + (r0 - pad) * resolution, origin[1] + (r1 + 1 + pad) * resolution)
    fig.colorbar(im, ax=ax, label="intensity (mean square, full scale)")
    ax.set(xlabel="x [m] (odom)", ylabel="y [m] (odom)", title="acoustic map")
    fig.savefig(folder / f"{stem}.png", dpi=100, bbox_inches="tight")
    plt.close(fig)


def draw_replay(
    path: Path,
    values: np.ndarray,
    resolution: float,
    origin: Sequence[float],
    poses: np.ndarray,
    decisions: Sequence[dict],
    title: str,
) -> None:
    """The final occupancy map with the trajectory and, from each decision pose, the waypoint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = np.asarray(values)
    n, m = values.shape
    extent = (origin[0], origin[0] + m * resolution, origin[1], origin[1] + n * resolution)
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.imshow(occupancy_image(values), cmap="gray", vmin=0, vmax=255, extent=extent)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    points = [poses[:, :2]] if len(poses) else []
    if len(poses):
        ax.plot(poses[:, 0], poses[:, 1], "-", color="tab:blue", lw=1.5, label="trajectory")
        ax.plot(*poses[0, :2], "o", color="tab:blue", ms=8, label="start")
    for i, d in enumerate(decisions):
        (x, y), (tx, ty) = d["pose"][:2], d["target"]
        points.append(np.array([[tx, ty]]))
        label = "waypoint" if i == 0 else None
        if d["stop"]:
            ax.plot(x, y, "x", color="tab:red", ms=10, mew=2, label="STOP" if label else None)
        else:
            ax.annotate("", (tx, ty), (x, y), arrowprops={"arrowstyle": "->", "color": "tab:green", "lw": 1.2})
            ax.plot(tx, ty, "s", color="tab:green", ms=5, label=label)
    if points:
        pts = np.vstack(points)
        lo, hi = pts.min(0) - 3.0, pts.max(0) + 3.0
        side = float(max(hi - lo))
        mid = (lo + hi) / 2
        ax.set_xlim(mid[0] - side / 2, mid[0] + side / 2)
        ax.set_ylim(mid[1] - side / 2, mid[1] + side / 2)
    ax.set(xlabel="x [m] (odom)", ylabel="y [m] (odom)", title=title)
    ax.legend(loc="upper right", fontsize=8)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
