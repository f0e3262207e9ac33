"""Episodes, the benchmark's scene and sound splits, and fixed episode files.

An episode is a scene, a start node and heading, a goal node (where the sound source is) and a
source sound. Episodes are kept only if the geodesic distance exceeds 4 m and the geodesic /
euclidean ratio exceeds 1.1 (SoundSpaces' filters), so goals are rarely a straight walk away.

The benchmark (version ``BENCHMARK_VERSION``) uses procedural homes split 59 / 10 / 11 into
train / val / test scenes (as Matterport3D), and the sound bank's 73 / 11 / 18 split. Its fixed
episode files live in ``avgen_sim/data/benchmark_<version>/``:

- ``val_unheard``:  500 episodes, val scenes, val sounds;
- ``test_unheard``: 1000 episodes, test scenes, test (unheard) sounds;
- ``test_heard``:   the same 1000 starts and goals with training (heard) sounds instead, so the
  two test splits differ only in what the agent hears.

Training episodes are sampled on the fly (train scenes x train sounds) from a seed.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from avgen_sim import sounds
from avgen_sim.errors import EpisodeError, in_file
from avgen_sim.geometry import segments_blocked
from avgen_sim.world import SceneEntry, SceneLibrary, home_id

BENCHMARK_VERSION = "v1"
EPISODE_FORMAT = "avgen-episodes"
DATA_DIR = Path(__file__).resolve().parent / "data"
MIN_GEODESIC = 4.0
MIN_RATIO = 1.1
MAX_STEPS = 500
SIGHT_BAND = (1.25, 1.5)  # camera height .. source height: what blocks the line of sight

SCENE_SEEDS = {"train": list(range(0, 59)), "val": list(range(59, 69)), "test": list(range(69, 80))}
# More training homes from the same generator (``env.extra_homes``): seeds from here up, far from every
# split's, so no val or test home can be among them.
EXTRA_TRAIN_SEED = 10_000
EPISODE_SPLITS = {  # split -> (scene split, sound split, number of episodes)
    "val_unheard": ("val", "val", 500),
    "test_unheard": ("test", "test", 1000),
    "test_heard": ("test", "train", 1000),
}


def scene_ids(split: str) -> list[str]:
    if split not in SCENE_SEEDS:
        raise EpisodeError(f"unknown scene split '{split}' (train, val or test)")
    return [home_id(s) for s in SCENE_SEEDS[split]]


def extra_train_home_ids(count: int) -> list[str]:
    """``count`` generated homes beyond the 59 of the train split (a training-only departure from
    the thesis' fixed scene set: the generator's homes are free, and more of them is what keeps a
    CPU run from memorising its few layouts)."""
    if count < 0:
        raise EpisodeError(f"the number of extra training homes must be at least 0, got {count}")
    held_out = set(SCENE_SEEDS["val"]) | set(SCENE_SEEDS["test"])
    seeds = range(EXTRA_TRAIN_SEED, EXTRA_TRAIN_SEED + count)
    assert not held_out.intersection(seeds)
    return [home_id(s) for s in seeds]


@dataclass(frozen=True)
class Episode:
    episode_id: str
    scene_id: str
    start: tuple[float, float]  # start node position [m]
    start_heading: int  # 0 +x, 1 +y, 2 -x, 3 -y
    goal: tuple[float, float]  # goal node position = sound source position [m]
    sound_id: str
    geodesic: float  # start-goal geodesic distance [m]
    euclidean: float
    oracle_actions: int  # fewest actions to reach the goal and STOP
    goal_in_sight: bool  # straight line from the start to the goal is free (at sight height)
    max_steps: int = MAX_STEPS

    def to_dict(self) -> dict:
        d = asdict(self)
        d["start"], d["goal"] = list(self.start), list(self.goal)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Episode:
        return cls(
            episode_id=str(d["episode_id"]),
            scene_id=str(d["scene_id"]),
            start=(float(d["start"][0]), float(d["start"][1])),
            start_heading=int(d["start_heading"]),
            goal=(float(d["goal"][0]), float(d["goal"][1])),
            sound_id=str(d["sound_id"]),
            geodesic=float(d["geodesic"]),
            euclidean=float(d["euclidean"]),
            oracle_actions=int(d["oracle_actions"]),
            goal_in_sight=bool(d["goal_in_sight"]),
            max_steps=int(d.get("max_steps", MAX_STEPS)),
        )


@dataclass(frozen=True)
class ResolvedEpisode:
    """An episode bound to its scene: node indices instead of positions."""

    episode: Episode
    entry: SceneEntry
    start_node: int
    goal_node: int


def resolve(episode: Episode, library: SceneLibrary) -> ResolvedEpisode:
    """Look the episode's nodes up in its scene; EpisodeError if they do not exist or connect."""
    entry = library.get(episode.scene_id)
    graph = entry.graph
    start = graph.node_at(*episode.start, tolerance=1e-3)
    goal = graph.node_at(*episode.goal, tolerance=1e-3)
    for name, node, xy in (("start", start, episode.start), ("goal", goal, episode.goal)):
        if node < 0 and len(graph.dropped_positions) and np.hypot(*(graph.dropped_positions - xy).T).min() < 1e-3:
            raise EpisodeError(
                f"episode {episode.episode_id}: {name} {xy} is unreachable: it lies in a part of "
                f"{episode.scene_id} that is not connected to the rest"
            )
    if start < 0:
        raise EpisodeError(
            f"episode {episode.episode_id}: start {episode.start} is not a navigable node of {episode.scene_id}"
        )
    if goal < 0:
        raise EpisodeError(
            f"episode {episode.episode_id}: goal {episode.goal} is not a navigable node of {episode.scene_id}"
        )
    if graph.distances_from(goal)[start] < 0:
        raise EpisodeError(
            f"episode {episode.episode_id}: goal {episode.goal} is unreachable from the start "
            f"{episode.start} in {episode.scene_id}"
        )
    return ResolvedEpisode(episode, entry, start, goal)


def goal_in_sight(entry: SceneEntry, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
    """Whether straight lines start -> goal (M, 2) cross nothing tall enough to block the view."""
    blockers = entry.scene.blocking_boxes(SIGHT_BAND)
    return ~segments_blocked(np.atleast_2d(start_xy), np.atleast_2d(goal_xy), blockers)


def make_episode(
    entry: SceneEntry, start: int, heading: int, goal: int, sound_id: str, episode_id: str, max_steps: int = MAX_STEPS
) -> Episode:
    graph = entry.graph
    hops = int(graph.distances_from(goal)[start])
    if hops < 0:
        raise EpisodeError(f"episode {episode_id}: goal unreachable from start in {entry.scene.scene_id}")
    p, q = graph.positions[start], graph.positions[goal]
    return Episode(
        episode_id=episode_id,
        scene_id=entry.scene.scene_id,
        start=(float(p[0]), float(p[1])),
        start_heading=int(heading),
        goal=(float(q[0]), float(q[1])),
        sound_id=sound_id,
        geodesic=hops * graph.grid_size,
        euclidean=float(np.hypot(*(q - p))),
        oracle_actions=int(graph.oracle_actions_to(goal)[start, heading]) + 1,
        goal_in_sight=bool(goal_in_sight(entry, p, q)[0]),
        max_steps=max_steps,
    )


def sample_episode(
    entry: SceneEntry,
    rng: np.random.Generator,
    sound_ids: Sequence[str],
    episode_id: str,
    max_tries: int = 200,
    max_steps: int = MAX_STEPS,
    max_geodesic: float = 0.0,
    min_geodesic: float = MIN_GEODESIC,
    min_ratio: float = MIN_RATIO,
) -> Episode:
    """A random episode of a scene that passes the filters (geodesic > ``min_geodesic``, 4 m, and
    geodesic / euclidean > ``min_ratio``, 1.1, as the benchmark; and geodesic <= ``max_geodesic``
    when that is set, a training curriculum)."""
    graph = entry.graph
    n = graph.num_nodes
    for _ in range(max_tries):
        goal = int(rng.integers(n))
        hops = graph.distances_from(goal)
        dist = hops * graph.grid_size
        eucl = np.hypot(*(graph.positions - graph.positions[goal]).T)
        ok = (hops >= 0) & (dist > min_geodesic) & (dist > min_ratio * np.maximum(eucl, 1e-9))
        if max_geodesic > 0:
            ok &= dist <= max_geodesic
        candidates = np.nonzero(ok)[0]
        if len(candidates) == 0:
            continue
        start = int(candidates[rng.integers(len(candidates))])
        heading = int(rng.integers(4))
        sound = str(sound_ids[int(rng.integers(len(sound_ids)))])
        return make_episode(entry, start, heading, goal, sound, episode_id, max_steps)
    raise EpisodeError(
        f"scene {entry.scene.scene_id}: no start/goal pair passes the episode filters "
        f"(geodesic > {min_geodesic} m, geodesic/euclidean > {min_ratio})"
    )


class EpisodeSampler:
    """Training episodes on the fly: a scene, then a filtered start / goal, then a sound."""

    def __init__(
        self,
        library: SceneLibrary,
        scene_list: Sequence[str],
        sound_ids: Sequence[str],
        seed: int = 0,
        max_steps: int = MAX_STEPS,
        max_geodesic: float = 0.0,
        min_geodesic: float = MIN_GEODESIC,
        min_ratio: float = MIN_RATIO,
    ) -> None:
        if not scene_list:
            raise EpisodeError("the episode sampler needs at least one scene")
        if not sound_ids:
            raise EpisodeError("the episode sampler needs at least one sound")
        self.library, self.scenes, self.sounds = library, list(scene_list), list(sound_ids)
        self.rng = np.random.default_rng(seed)
        self.max_steps = max_steps
        self.max_geodesic = max_geodesic
        self.min_geodesic, self.min_ratio = min_geodesic, min_ratio
        self.count = 0

    def reseed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.count = 0

    def sample(self) -> Episode:
        scene = self.scenes[int(self.rng.integers(len(self.scenes)))]
        self.count += 1
        return sample_episode(
            self.library.get(scene),
            self.rng,
            self.sounds,
            f"train/{self.count:07d}",
            max_steps=self.max_steps,
            max_geodesic=self.max_geodesic,
            min_geodesic=self.min_geodesic,
            min_ratio=self.min_ratio,
        )

    def __iter__(self) -> Iterator[Episode]:
        while True:
            yield self.sample()


# -- fixed benchmark files -----------------------------------------------------------------------
def benchmark_dir(version: str = BENCHMARK_VERSION) -> Path:
    return DATA_DIR / f"benchmark_{version}"


def save_episodes(path: Path, split: str, episodes: Sequence[Episode], meta: dict) -> None:
    doc = {
        "format": EPISODE_FORMAT,
        "version": BENCHMARK_VERSION,
        "split": split,
        **meta,
        "episodes": [e.to_dict() for e in episodes],
    }
    path.write_text(json.dumps(doc, indent=0, separators=(",", ":")) + "\n")


def load_episode_file(path: str | Path) -> list[Episode]:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise EpisodeError(in_file(path, f"cannot read episode file ({exc.strerror or exc})")) from None
    except json.JSONDecodeError as exc:
        raise EpisodeError(in_file(path, f"not valid JSON (line {exc.lineno}: {exc.msg})")) from None
    if not isinstance(doc, dict) or doc.get("format") != EPISODE_FORMAT:
        raise EpisodeError(in_file(path, f"not an {EPISODE_FORMAT} file"))
    if doc.get("version") != BENCHMARK_VERSION:
        raise EpisodeError(
            in_file(
                path,
                f"episode file version {doc.get('version')!r} is not supported (this build reads {BENCHMARK_VERSION})",
            )
        )
    try:
        return [Episode.from_dict(d) for d in doc["episodes"]]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise EpisodeError(in_file(path, f"malformed episode ({type(exc).__name__}: {exc})")) from None


def load_split(split: str, version: str = BENCHMARK_VERSION) -> list[Episode]:
    if split not in EPISODE_SPLITS:
        raise EpisodeError(f"unknown episode split '{split}' (one of {', '.join(EPISODE_SPLITS)})")
    return load_episode_file(benchmark_dir(version) / f"{split}.json")


def build_benchmark(library: SceneLibrary, seed: int = 2024) -> dict[str, list[Episode]]:
    """Regenerate every fixed split deterministically (what ``make_benchmark`` writes)."""
    out: dict[str, list[Episode]] = {}
    for split in ("val_unheard", "test_unheard"):
        scene_split, sound_split, count = EPISODE_SPLITS[split]
        rng = np.random.default_rng([seed, len(out)])
        ids = scene_ids(scene_split)
        sound_list = sounds.split_ids(sound_split)
        episodes = []
        for i in range(count):
            entry = library.get(ids[i % len(ids)])  # scenes round-robin: equal weight per scene
            ep = sample_episode(entry, rng, sound_list, f"{split}/{i:04d}")
            episodes.append(ep)
        out[split] = episodes
    # test_heard: same geometry as test_unheard, training sounds (assigned round-robin, seeded order).
    rng = np.random.default_rng([seed, 99])
    heard = list(rng.permutation(sounds.split_ids("train")))
    out["test_heard"] = [
        Episode(**{**asdict(e), "episode_id": f"test_heard/{i:04d}", "sound_id": str(heard[i % len(heard)])})
        for i, e in enumerate(out["test_unheard"])
    ]
    return out


def manifest(library: SceneLibrary) -> dict:
    """Scene splits with checksums: reloading the benchmark verifies that the scenes are the ones
    the episodes were made for."""
    return {
        "format": "avgen-benchmark",
        "version": BENCHMARK_VERSION,
        "nav": {
            "grid_size": library.nav.grid_size,
            "agent_radius": library.nav.agent_radius,
            "obstacle_band": list(library.nav.obstacle_band),
        },
        "filters": {"min_geodesic": MIN_GEODESIC, "min_ratio": MIN_RATIO, "max_steps": MAX_STEPS},
        "scenes": {
            split: {sid: library.get(sid).scene.checksum() for sid in scene_ids(split)} for split in SCENE_SEEDS
        },
        "sounds": {split: sounds.split_ids(split) for split in ("train", "val", "test")},
        "episode_splits": {k: {"scenes": v[0], "sounds": v[1], "episodes": v[2]} for k, v in EPISODE_SPLITS.items()},
    }


def benchmark_report(library: SceneLibrary, splits: dict[str, list[Episode]]) -> dict:
    """Statistics of the benchmark: what makes it hard, in numbers."""
    report: dict = {"version": BENCHMARK_VERSION, "scenes": {}, "episodes": {}}
    for split, ids in SCENE_SEEDS.items():
        entries = [library.get(home_id(s)) for s in ids]
        nodes = np.array([e.graph.num_nodes for e in entries])
        rooms = np.array([len(e.scene.rooms) for e in entries])
        area = np.array([e.scene.size[0] * e.scene.size[1] for e in entries])
        report["scenes"][split] = {
            "count": len(ids),
            "nodes_per_scene": {"mean": float(nodes.mean()), "min": int(nodes.min()), "max": int(nodes.max())},
            "rooms_per_scene": {"mean": float(rooms.mean()), "min": int(rooms.min()), "max": int(rooms.max())},
            "floor_area_m2": {"mean": float(area.mean()), "min": float(area.min()), "max": float(area.max())},
        }
    edges = list(range(4, 27, 2))
    for split, eps in splits.items():
        geo = np.array([e.geodesic for e in eps])
        hist, _ = np.histogram(geo, bins=[*edges, np.inf])
        report["episodes"][split] = {
            "count": len(eps),
            "geodesic_m": {"mean": float(geo.mean()), "min": float(geo.min()), "max": float(geo.max())},
            "geodesic_histogram": {
                f"{lo}-{hi}" if hi != np.inf else f">={lo}": int(c)
                for lo, hi, c in zip(edges, [*edges[1:], np.inf], hist, strict=True)
            },
            "goal_not_in_sight_share": float(np.mean([not e.goal_in_sight for e in eps])),
            "mean_oracle_actions": float(np.mean([e.oracle_actions for e in eps])),
            "scenes": len({e.scene_id for e in eps}),
            "sounds": dict(sorted(Counter(sounds.spec_of(e.sound_id).family for e in eps).items())),
        }
    return report
