"""The environment API shared by training and ``sim_node``.

:class:`BatchedNavEnv` steps many agents at once with vectorised NumPy: the navigation graphs of
all scenes in use are concatenated into one transition table, so a step is a few array
operations whatever the number of environments; depth images come from a cache keyed by
(node, heading) and only cache misses are rendered. :class:`AudioNavEnv` is the single-agent
gymnasium environment on top of it.

Observations (dict): ``depth`` (H, W, 1) float32 metres (REP-118), ``pose`` (3,) float32 odometry
(x, y, yaw) in the episode's ``odom`` frame (the start pose is the origin, as a robot's odometry),
and with an audio provider attached (:class:`avgen_sim.audio.AudioRenderer`): ``audio`` (2,
samples) float32, ``spectrogram`` (65, 26, 2) and ``intensity`` () (:mod:`avgen_sim.features`).
Rewards as SoundSpaces: ``success_reward`` for STOP at the goal, ``distance_reward_scale`` per
metre of geodesic progress, ``slack_reward`` every step. Optional, 0 in SoundSpaces: a STOP away
from the goal gets ``wrong_stop_reward`` plus ``-wrong_stop_distance_scale`` per metre of geodesic
distance still to go (a terminal term that takes back the progress reward of a stop short of the
goal; the cpu training presets use it, see their configs).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np

from avgen_sim.episodes import MAX_STEPS, Episode, EpisodeSampler, ResolvedEpisode, resolve
from avgen_sim.errors import EpisodeError
from avgen_sim.metrics import episode_metrics
from avgen_sim.navgraph import HEADING_YAW, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from avgen_sim.world import SceneEntry, SceneLibrary


@dataclass(frozen=True)
class RewardConfig:
    success_reward: float = 10.0
    distance_reward_scale: float = 0.25  # AV-WaN / AV-GeN; AV-NAV uses 1.0
    slack_reward: float = -0.01
    wrong_stop_reward: float = 0.0
    wrong_stop_distance_scale: float = 0.0


@dataclass(frozen=True)
class EnvConfig:
    observations: tuple[str, ...] = ("depth", "pose")  # + "audio" with an audio provider
    reward: RewardConfig = field(default_factory=RewardConfig)
    max_steps: int = MAX_STEPS
    depth_cache_size: int = 2048  # images (64 KB each at 128 x 128)


class AudioProvider(Protocol):
    """What the acoustics module plugs in: binaural audio heard by listeners at grid poses."""

    sample_rate: int
    samples_per_step: int

    def begin_episode(self, env_index: int, resolved: ResolvedEpisode) -> None: ...

    def render(
        self,
        env_indices: np.ndarray,
        entries: Sequence[SceneEntry],
        listener_xy: np.ndarray,
        listener_yaw: np.ndarray,
        step: np.ndarray,
    ) -> np.ndarray: ...


class _DepthCache:
    """Fixed-capacity image cache over integer keys, vectorised lookups, round-robin eviction."""

    def __init__(self, capacity: int, shape: tuple[int, int]) -> None:
        self.capacity = max(1, capacity)
        self.images = np.zeros((self.capacity, *shape), dtype=np.float32)
        self.owner = np.full(self.capacity, -1, dtype=np.int64)
        self.slot_of = np.full(0, -1, dtype=np.int64)
        self.cursor = 0
        self.hits = self.misses = 0

    def grow(self, num_keys: int) -> None:
        if num_keys > len(self.slot_of):
            self.slot_of = np.concatenate([self.slot_of, np.full(num_keys - len(self.slot_of), -1, dtype=np.int64)])

    def lookup(self, keys: np.ndarray, render) -> np.ndarray:
        slots = self.slot_of[keys]
        missing = np.unique(keys[slots < 0])
        self.misses += len(missing)
        self.hits += len(keys) - int((slots < 0).sum())
        for key in missing.tolist():
            slot = self.cursor
            self.cursor = (self.cursor + 1) % self.capacity
            if self.owner[slot] >= 0:
                self.slot_of[self.owner[slot]] = -1
            self.images[slot] = render(key)
            self.owner[slot] = key
            self.slot_of[key] = slot
        return self.images[self.slot_of[keys]]


class BatchedNavEnv:
    """``num_envs`` agents in one vectorised simulator (episodes from a sampler or a fixed list)."""

    def __init__(
        self,
        library: SceneLibrary,
        episodes: EpisodeSampler | Sequence[Episode],
        num_envs: int = 1,
        config: EnvConfig | None = None,
        audio: AudioProvider | None = None,
        autoreset: bool = True,
    ) -> None:
        if num_envs < 1:
            raise ValueError("num_envs must be at least 1")
        self.library = library
        self.config = config or EnvConfig()
        self.num_envs = num_envs
        self.audio = audio
        self.autoreset = autoreset
        if {"audio", "spectrogram", "intensity"} & set(self.config.observations) and audio is None:
            raise ValueError("audio observations need an audio provider (avgen_sim.audio.AudioRenderer)")
        self._sampler = episodes if isinstance(episodes, EpisodeSampler) else None
        self._fixed = None if self._sampler else list(episodes)
        if self._fixed is not None and not self._fixed:
            raise EpisodeError("no episodes given")
        self._next_fixed = 0
        cam = library.camera
        self._depth = _DepthCache(self.config.depth_cache_size, (cam.height, cam.width))
        # Global tables over every scene in use.
        self._scene_ids: list[str] = []
        self._scene_index: dict[str, int] = {}
        self._entries: list[SceneEntry] = []
        self._offsets: list[int] = []
        self._neighbors = np.zeros((0, 4), dtype=np.int64)
        self._positions = np.zeros((0, 2))
        self._node_scene = np.zeros(0, dtype=np.int64)
        self._offset_arr = np.zeros(0, dtype=np.int64)
        self._grid_arr = np.zeros(0)
        self._max_nodes = 1
        E = num_envs
        self.scene = np.zeros(E, dtype=np.int64)
        self.node = np.zeros(E, dtype=np.int64)  # global node index
        self.heading = np.zeros(E, dtype=np.int64)
        self.goal = np.zeros(E, dtype=np.int64)
        self.steps = np.zeros(E, dtype=np.int64)
        self.path_length = np.zeros(E)
        self.collisions = np.zeros(E, dtype=np.int64)
        self.distance = np.zeros(E)  # geodesic distance to the goal [m]
        self.geodesic_start = np.zeros(E)
        self.oracle_actions = np.zeros(E, dtype=np.int64)
        self.max_steps = np.full(E, self.config.max_steps, dtype=np.int64)
        self.start_pose = np.zeros((E, 3))
        self._hops = np.zeros((E, 1), dtype=np.int32)  # hop distance to the goal of env e, per local node
        self.episodes: list[Episode | None] = [None] * E
        self.resolved: list[ResolvedEpisode | None] = [None] * E
        self.trajectories: list[list[int]] = [[] for _ in range(E)]
        self.actions_taken: list[list[int]] = [[] for _ in range(E)]  # per episode, for replays and equivalence

    # -- scene registry -----------------------------------------------------------------------
    def _register(self, entry: SceneEntry) -> int:
        sid = entry.scene.scene_id
        if sid in self._scene_index:
            return self._scene_index[sid]
        idx = len(self._scene_ids)
        offset = len(self._positions)
        g = entry.graph
        self._scene_ids.append(sid)
        self._scene_index[sid] = idx
        self._entries.append(entry)
        self._offsets.append(offset)
        self._neighbors = np.concatenate([self._neighbors, np.where(g.neighbors >= 0, g.neighbors + offset, -1)])
        self._positions = np.concatenate([self._positions, g.positions])
        self._node_scene = np.concatenate([self._node_scene, np.full(g.num_nodes, idx, dtype=np.int64)])
        self._offset_arr = np.append(self._offset_arr, offset)
        self._grid_arr = np.append(self._grid_arr, g.grid_size)
        self._depth.grow(len(self._positions) * 4)
        if g.num_nodes > self._max_nodes:
            pad = np.full((self.num_envs, g.num_nodes - self._max_nodes), -1, dtype=np.int32)
            self._hops = np.concatenate([self._hops, pad], axis=1)
            self._max_nodes = g.num_nodes
        return idx

    def entry(self, env: int) -> SceneEntry:
        return self._entries[int(self.scene[env])]

    def local_node(self, env: int) -> int:
        return int(self.node[env] - self._offsets[int(self.scene[env])])

    # -- episodes -----------------------------------------------------------------------------
    def _next_episode(self) -> Episode:
        if self._sampler is not None:
            return self._sampler.sample()
        ep = self._fixed[self._next_fixed % len(self._fixed)]
        self._next_fixed += 1
        return ep

    def reset_env(self, env: int, episode: Episode | None = None) -> ResolvedEpisode:
        episode = episode or self._next_episode()
        res = resolve(episode, self.library)
        idx = self._register(res.entry)
        off = self._offsets[idx]
        g = res.entry.graph
        self.scene[env] = idx
        self.node[env] = off + res.start_node
        self.heading[env] = episode.start_heading
        self.goal[env] = off + res.goal_node
        self.steps[env] = 0
        self.path_length[env] = 0.0
        self.collisions[env] = 0
        hops = g.distances_from(res.goal_node)
        self._hops[env, :] = -1
        self._hops[env, : len(hops)] = hops
        self.distance[env] = self.geodesic_start[env] = hops[res.start_node] * g.grid_size
        self.oracle_actions[env] = int(g.oracle_actions_to(res.goal_node)[res.start_node, episode.start_heading]) + 1
        self.max_steps[env] = min(episode.max_steps, self.config.max_steps)
        x, y = g.positions[res.start_node]
        self.start_pose[env] = (x, y, HEADING_YAW[episode.start_heading])
        self.episodes[env] = episode
        self.resolved[env] = res
        self.trajectories[env] = [res.start_node]
        self.actions_taken[env] = []
        if self.audio is not None:
            self.audio.begin_episode(env, res)
        return res

    def reset(self, episodes: Sequence[Episode] | None = None) -> dict[str, np.ndarray]:
        for env in range(self.num_envs):
            self.reset_env(env, episodes[env] if episodes is not None else None)
        return self.observe()

    # -- observations -------------------------------------------------------------------------
    def map_pose(self, envs: np.ndarray | None = None) -> np.ndarray:
        envs = np.arange(self.num_envs) if envs is None else envs
        xy = self._positions[self.node[envs]]
        return np.column_stack([xy, HEADING_YAW[self.heading[envs]]])

    def odom_pose(self, envs: np.ndarray | None = None) -> np.ndarray:
        """Pose in the episode's odom frame: the start pose is the origin."""
        envs = np.arange(self.num_envs) if envs is None else envs
        pose = self.map_pose(envs)
        x0, y0, yaw0 = self.start_pose[envs].T
        dx, dy = pose[:, 0] - x0, pose[:, 1] - y0
        c, s = np.cos(yaw0), np.sin(yaw0)
        yaw = np.mod(pose[:, 2] - yaw0 + np.pi, 2 * np.pi) - np.pi
        return np.column_stack([c * dx + s * dy, -s * dx + c * dy, yaw])

    def _render_depth(self, key: int) -> np.ndarray:
        node, heading = divmod(key, 4)
        entry = self._entries[int(self._node_scene[node])]
        x, y = self._positions[node]
        return entry.depth.render(float(x), float(y), float(HEADING_YAW[heading]))

    def depth(self, envs: np.ndarray | None = None) -> np.ndarray:
        envs = np.arange(self.num_envs) if envs is None else envs
        return self._depth.lookup(self.node[envs] * 4 + self.heading[envs], self._render_depth)

    def observe(self, envs: np.ndarray | None = None) -> dict[str, np.ndarray]:
        envs = np.arange(self.num_envs) if envs is None else np.asarray(envs)
        obs: dict[str, np.ndarray] = {}
        keys = self.config.observations
        if "depth" in keys:
            obs["depth"] = self.depth(envs)[..., None]
        if "pose" in keys:
            obs["pose"] = self.odom_pose(envs).astype(np.float32)
        if "audio" in keys or "spectrogram" in keys or "intensity" in keys:
            pose = self.map_pose(envs)
            entries = [self.entry(e) for e in envs.tolist()]
            if "audio" in keys:
                obs["audio"] = self.audio.render(envs, entries, pose[:, :2], pose[:, 2], self.steps[envs])
            if "spectrogram" in keys or "intensity" in keys:
                spec, value = self.audio.render_features(envs, entries, pose[:, :2], pose[:, 2], self.steps[envs])
                if "spectrogram" in keys:
                    obs["spectrogram"] = spec
                if "intensity" in keys:
                    obs["intensity"] = value
        return obs

    # -- stepping -----------------------------------------------------------------------------
    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        """Apply one action per env. Returns obs, reward, terminated, truncated, infos; ``infos``
        holds per-env ``metrics`` (and ``episode``) for the envs whose episode ended this step.
        ``active`` (bool per env) steps only those envs; the others keep their state and get no
        reward (a waypoint wrapper whose planners finish at different times)."""
        actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)
        act = np.ones(self.num_envs, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if ((actions[act] < STOP) | (actions[act] > TURN_RIGHT)).any():
            raise ValueError(f"actions must be in 0..3, got {actions.tolist()}")
        cfg = self.config.reward
        forward = self._neighbors[self.node, self.heading]
        moving = act & (actions == MOVE_FORWARD)
        moved = moving & (forward >= 0)
        self.collisions += moving & (forward < 0)
        self.node = np.where(moved, forward, self.node)
        turn = np.where(actions == TURN_LEFT, 1, np.where(actions == TURN_RIGHT, -1, 0))
        self.heading = (self.heading + np.where(act, turn, 0)) % 4
        offsets = self._offset_arr[self.scene]
        grid = self._grid_arr[self.scene]
        self.path_length += moved * grid
        self.steps += act
        previous = self.distance
        self.distance = self.goal_hops() * grid
        stop = act & (actions == STOP)
        success = stop & (self.node == self.goal)
        reward = (
            cfg.slack_reward
            + cfg.distance_reward_scale * (previous - self.distance)
            + cfg.success_reward * success
            + (cfg.wrong_stop_reward - cfg.wrong_stop_distance_scale * self.distance) * (stop & ~success)
        )
        reward = np.where(act, reward, 0.0)
        terminated = stop
        truncated = act & ~stop & (self.steps >= self.max_steps)
        for env in np.nonzero(moved)[0].tolist():
            self.trajectories[env].append(int(self.node[env] - offsets[env]))
        for env in np.nonzero(act)[0].tolist():
            self.actions_taken[env].append(int(actions[env]))
        infos: dict[str, Any] = {"success": success.copy()}
        done = np.nonzero(terminated | truncated)[0]
        if len(done):
            infos["metrics"] = {}
            infos["episode"] = {}
            infos["trajectory"] = {}
            infos["actions"] = {}
            for env in done.tolist():
                infos["metrics"][env] = episode_metrics(
                    bool(success[env]),
                    self.geodesic_start[env],
                    self.path_length[env],
                    self.distance[env],
                    int(self.steps[env]),
                    int(self.oracle_actions[env]),
                    int(self.collisions[env]),
                ).as_dict()
                infos["episode"][env] = self.episodes[env]
                infos["trajectory"][env] = list(self.trajectories[env])
                infos["actions"][env] = list(self.actions_taken[env])
                if self.autoreset:
                    self.reset_env(env)
        obs = self.observe()
        return obs, reward.astype(np.float32), terminated, truncated, infos

    def oracle_actions_now(self) -> np.ndarray:
        """The oracle (shortest-path follower) action of every env."""
        out = np.zeros(self.num_envs, dtype=np.int64)
        for env in range(self.num_envs):
            res = self.resolved[env]
            out[env] = res.entry.graph.oracle_action(self.local_node(env), int(self.heading[env]), res.goal_node)
        return out

    def oracle_action_sets(self) -> np.ndarray:
        """(E, 4) bool: the actions of every env that keep to an oracle path (imitation labels)."""
        return np.stack(
            [
                self.resolved[e].entry.graph.oracle_action_set(
                    self.local_node(e), int(self.heading[e]), self.resolved[e].goal_node
                )
                for e in range(self.num_envs)
            ]
        )

    def goal_hops(self) -> np.ndarray:
        """(E,) int: navigation-graph hops from each env's node to its goal (0: on the goal node, -1:
        not connected). Privileged: the geodesic distance of the reward and the metrics, and the
        decisions ``imitation.arrival_weight`` weights."""
        offsets = self._offset_arr[self.scene]
        return self._hops[np.arange(self.num_envs), self.node - offsets]

    def goal_vectors(self) -> np.ndarray:
        """(E, 3) float32: where each env's goal is from the agent, in its own frame (REP-103:
        x ahead, y left) as (cos bearing, sin bearing, log(1 + metres)), straight-line. Privileged:
        the training target of the auxiliary goal head, never an observation."""
        pose = self.map_pose()
        goal = np.array([self.resolved[e].episode.goal for e in range(self.num_envs)], dtype=np.float64)
        d = goal - pose[:, :2]
        bearing = np.arctan2(d[:, 1], d[:, 0]) - pose[:, 2]
        dist = np.hypot(d[:, 0], d[:, 1])
        return np.column_stack([np.cos(bearing), np.sin(bearing), np.log1p(dist)]).astype(np.float32)

    @property
    def depth_cache_stats(self) -> dict[str, int]:
        return {"hits": self._depth.hits, "misses": self._depth.misses, "capacity": self._depth.capacity}


class AudioNavEnv(gym.Env):
    """Single-agent gymnasium environment (no auto-reset): ``reset(seed=..., options=...)``,
    ``step(action)``. ``options`` may hold ``episode`` (an Episode) to start a given episode."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self,
        library: SceneLibrary,
        episodes: EpisodeSampler | Sequence[Episode],
        config: EnvConfig | None = None,
        audio: AudioProvider | None = None,
    ) -> None:
        super().__init__()
        self.core = BatchedNavEnv(library, episodes, 1, config, audio, autoreset=False)
        cam = library.camera
        spaces: dict[str, gym.Space] = {}
        keys = self.core.config.observations
        if "depth" in keys:
            spaces["depth"] = gym.spaces.Box(-np.inf, np.inf, (cam.height, cam.width, 1), np.float32)
        if "pose" in keys:
            spaces["pose"] = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
        if "audio" in keys:
            spaces["audio"] = gym.spaces.Box(-np.inf, np.inf, (2, audio.samples_per_step), np.float32)
        if "spectrogram" in keys:
            frames = 1 + audio.samples_per_step // 160
            spaces["spectrogram"] = gym.spaces.Box(0, np.inf, (65, -(-frames // 4), 2), np.float32)
        if "intensity" in keys:
            spaces["intensity"] = gym.spaces.Box(0, np.inf, (), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Discrete(4)
        self._sampler = episodes if isinstance(episodes, EpisodeSampler) else None

    def _single(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: v[0] for k, v in obs.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            if self._sampler is not None:
                self._sampler.reseed(seed)
            else:
                self.core._next_fixed = 0
        episode = (options or {}).get("episode")
        res = self.core.reset_env(0, episode)
        info = {"episode": res.episode, "geodesic": float(self.core.geodesic_start[0])}
        return self._single(self.core.observe()), info

    def step(self, action):
        obs, reward, terminated, truncated, infos = self.core.step(np.array([int(action)]))
        info: dict[str, Any] = {"success": bool(infos["success"][0]), "collisions": int(self.core.collisions[0])}
        if "metrics" in infos:
            info["metrics"] = infos["metrics"][0]
        return self._single(obs), float(reward[0]), bool(terminated[0]), bool(truncated[0]), info
