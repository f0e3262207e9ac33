"""The environments the policies learn in, on the simulator, perception and planner cores the
nodes use (one definition of what the agent sees).

:class:`WaypointEnv` (AV-WaN / AV-GeN): each decision the policy picks one of 81 waypoints; the
planner executes up to 10 low-level actions towards it, the occupancy and acoustic maps are
updated after every low-level step from the depth and audio heard there, and the next
observation is the spectrogram at the new pose, the egocentric crops of both maps and the
waypoints' navigability mask. The decision's reward is the sum of its low-level rewards.

:class:`LowLevelEnv` (AV-NAV): one action per step; depth and spectrogram.

Both can draw an augmented source sound per episode and an alternative sound per step (AFSO):
the alternative spectrogram is the same BRIR heard with another training sound.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from avgen_perception.acoustic_map import AcousticMap, AcousticMapConfig
from avgen_perception.occupancy import OccupancyConfig, OccupancyMap
from avgen_planner.planner import (
    NUM_WAYPOINTS,
    STOP_INDEX,
    Lattice,
    PlannerConfig,
    WaypointPlanner,
    lattice_mask,
    waypoint_offset,
    waypoint_positions,
)
from avgen_policy.augment import SoundAugmenter
from avgen_sim.audio import AudioRenderer, fft_module, render, render_steady
from avgen_sim.env import BatchedNavEnv, EnvConfig, RewardConfig
from avgen_sim.episodes import Episode, EpisodeSampler
from avgen_sim.features import spectrogram
from avgen_sim.navgraph import STOP
from avgen_sim.world import SceneLibrary

AHEAD_INDEX = next(i for i in range(NUM_WAYPOINTS) if waypoint_offset(i) == (1, 0))  # one node straight ahead


@dataclass(frozen=True)
class WaypointEnvConfig:
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    acoustic: AcousticMapConfig = field(default_factory=AcousticMapConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    max_steps: int = 500
    depth_cache: int = 8192  # depth images kept per env set (64 KB each, allocated as used): scenes are revisited
    map_crop: int = 200  # cells of the egocentric geometric crop (0.1 m)
    map_pool: int = 1  # max-pool factor applied to the crop for the network
    # The oracle confirms the goal before its STOP (``imitation.probe_goal``): on its first arrival
    # it steps to a neighbour node and comes back (:meth:`WaypointEnv.oracle_targets`).
    probe_goal: bool = False


def pool_max(x: np.ndarray, k: int) -> np.ndarray:
    """Max-pool the last two axes by k (the crop side must be a multiple of k).

    As the maximum of the k * k strided sub-grids: 20 times faster than a reduction over the
    axes of a (h / k, k, w / k, k) reshape (1.7 ms for a 2 x 192 x 192 crop), the same values."""
    if k == 1:
        return x
    h, w = x.shape[-2:]
    if h % k or w % k:
        raise ValueError(f"pool_max: sides {h} x {w} must be multiples of {k}")
    return np.maximum.reduce([x[..., i::k, j::k] for i in range(k) for j in range(k)])


def arrival_flags(core: BatchedNavEnv) -> np.ndarray:
    """(E,) bool: the agent stands on the goal node or on a neighbour of it, where the imitated
    agents fail most (a STOP one node short, no STOP on arrival); the imitation loss weighs these
    decisions by ``imitation.arrival_weight``."""
    hops = core.goal_hops()
    return (hops >= 0) & (hops <= 1)


class AugmentedAudio:
    """The environments' audio provider: an :class:`AudioRenderer` whose per-episode source is
    drawn through sound augmentation, plus AFSO's alternative spectrograms."""

    def __init__(self, renderer: AudioRenderer, augmenter: SoundAugmenter | None = None) -> None:
        self.renderer, self.augmenter = renderer, augmenter
        self.sample_rate = renderer.sample_rate
        self.samples_per_step = renderer.samples_per_step

    def begin_episode(self, env: int, resolved) -> None:
        if self.augmenter is not None:
            sound = self.augmenter.draw(base=resolved.episode.sound_id)
            self.renderer.begin_episode(env, resolved, sound.clip, sound.key)
        else:
            self.renderer.begin_episode(env, resolved)

    def render(self, *args):
        return self.renderer.render(*args)

    def render_features(self, *args):
        return self.renderer.render_features(*args)

    def heard(self, env: int, listener_xy, yaw: float, step: int) -> np.ndarray:
        return self.renderer.heard(env, listener_xy, yaw, step)

    def heard_intensity(self, env: int, listener_xy, yaw: float, step: int) -> float:
        return self.renderer.heard_intensity(env, listener_xy, yaw, step)

    def alternative_spectrogram(self, env: int, entry, listener_xy, yaw: float, step: int) -> np.ndarray:
        """The same BRIR (same place, same goal) heard with another training sound, drawn fresh."""
        r = self.renderer
        source = r._episodes[env].source
        clip = self.augmenter.draw().clip if self.augmenter is not None else r._episodes[env].clip
        if r.onset_mode == "steady" and len(clip) == r.samples_per_step:
            spectra = (fft_module().rfft(clip.astype(np.float64)), r.folded(entry, source, listener_xy, yaw))
            return spectrogram(render_steady(clip, None, step, r.samples_per_step, spectra))
        return spectrogram(
            render(clip, r.brir(entry, source, listener_xy, yaw).data, step, r.samples_per_step, r.onset_mode)
        )


class WaypointEnv:
    """``num_envs`` AV-WaN environments: ``reset()``, ``step(waypoints)``."""

    def __init__(
        self,
        library: SceneLibrary,
        episodes: EpisodeSampler | Sequence[Episode],
        num_envs: int,
        config: WaypointEnvConfig | None = None,
        audio: AudioRenderer | None = None,
        augmenter: SoundAugmenter | None = None,
        alternatives: bool = False,
        autoreset: bool = True,
        oracle_labels: bool = False,
        goal_labels: bool = False,
    ) -> None:
        self.config = cfg = config or WaypointEnvConfig()
        self.oracle_labels = oracle_labels  # observations carry "oracle": the oracle's choices (imitation)
        self.goal_labels = goal_labels  # observations carry "goal": the goal head's target
        if cfg.map_crop % cfg.map_pool:
            raise ValueError(f"map_crop {cfg.map_crop} must be a multiple of map_pool {cfg.map_pool}")
        self.audio = AugmentedAudio(audio or AudioRenderer(), augmenter)
        self.alternatives = alternatives
        self.core = BatchedNavEnv(
            library,
            episodes,
            num_envs,
            EnvConfig(
                observations=("depth", "pose"),
                reward=cfg.reward,
                max_steps=cfg.max_steps,
                depth_cache_size=cfg.depth_cache,
            ),
            audio=self.audio,
            autoreset=False,
        )
        self.num_envs = num_envs
        self.autoreset = autoreset
        self.maps = [OccupancyMap(cfg.occupancy, library.camera) for _ in range(num_envs)]
        self.acoustic = [AcousticMap(cfg.acoustic) for _ in range(num_envs)]
        self.planners = [WaypointPlanner(cfg.planner) for _ in range(num_envs)]
        # The lattice of each env's navigability mask, handed to its planner with the next waypoint;
        # forgotten whenever that env's map changes.
        self._lattices: list[Lattice | None] = [None] * num_envs
        self.decisions = np.zeros(num_envs, dtype=np.int64)
        # Decisions begun on the goal node after one begun elsewhere, per env and episode (the
        # probing oracle's arrivals), and whether the last tracked decision began on the goal.
        self.goal_arrivals = np.zeros(num_envs, dtype=np.int64)
        self._on_goal = np.zeros(num_envs, dtype=bool)

    # -- observations -------------------------------------------------------------------------
    def _perceive(self, envs: np.ndarray, depth: np.ndarray, pose: np.ndarray) -> None:
        """Update both maps of ``envs`` from what they see and hear now."""
        map_pose = self.core.map_pose(envs)
        for i, env in enumerate(envs.tolist()):
            self._lattices[env] = None
            self.maps[env].update(depth[i], pose[i])
            value = self.audio.heard_intensity(env, map_pose[i, :2], float(map_pose[i, 2]), int(self.core.steps[env]))
            self.acoustic[env].write(float(pose[i, 0]), float(pose[i, 1]), value)

    def _track_arrivals(self) -> None:
        """Count each env's arrivals on the goal node (idempotent while the agent stays put, so
        observing twice at one decision counts once)."""
        on_goal = self.core.goal_hops() == 0
        self.goal_arrivals += on_goal & ~self._on_goal
        self._on_goal = on_goal

    def _begin(self, envs: np.ndarray) -> None:
        self.goal_arrivals[envs] = 0
        self._on_goal[envs] = False
        for env in envs.tolist():
            self._lattices[env] = None
            self.maps[env].reset()
            self.acoustic[env].reset()
            self.planners[env].reset()  # the planner config's seed, as planner_node does
        obs = self.core.observe(envs)
        self._perceive(envs, obs["depth"][..., 0], obs["pose"].astype(np.float64))

    def observe(self) -> dict[str, np.ndarray]:
        cfg = self.config
        envs = np.arange(self.num_envs)
        pose = self.core.odom_pose(envs)
        map_pose = self.core.map_pose(envs)
        spec, _ = self.audio.render_features(
            envs, [self.core.entry(e) for e in envs.tolist()], map_pose[:, :2], map_pose[:, 2], self.core.steps
        )
        occ = np.stack(
            [pool_max(self.maps[e].egocentric_crop(pose[e], cfg.map_crop), cfg.map_pool) for e in envs.tolist()]
        )
        acoustic = np.stack([self.acoustic[e].egocentric_crop(pose[e]) for e in envs.tolist()])
        for e in envs.tolist():
            self._lattices[e] = self.planners[e].navigable_lattice(self.maps[e], tuple(pose[e]))
        navigable = np.stack([lattice_mask(lattice) for lattice in self._lattices])
        navigable[:, STOP_INDEX] = True
        obs = {"spectrogram": spec, "occupancy": occ.astype(np.float32), "acoustic": acoustic, "navigable": navigable}
        if self.config.probe_goal:  # only the probing oracle reads the arrivals
            self._track_arrivals()
        if self.oracle_labels:
            obs["oracle"] = self.oracle_targets()
            obs["arrival"] = arrival_flags(self.core)
        if self.goal_labels:
            obs["goal"] = self.core.goal_vectors()
        if self.alternatives:
            obs["alt_spectrogram"] = np.stack(
                [
                    self.audio.alternative_spectrogram(
                        e, self.core.entry(e), map_pose[e, :2], float(map_pose[e, 2]), int(self.core.steps[e])
                    )
                    for e in envs.tolist()
                ]
            )
        return obs

    def reset(self, episodes: Sequence[Episode] | None = None) -> dict[str, np.ndarray]:
        self.core.reset(episodes)
        self._begin(np.arange(self.num_envs))
        return self.observe()

    def reset_one(self, env: int, episode: Episode | None = None) -> None:
        """Start a new episode in one env (evaluation refills finished slots this way)."""
        self.core.reset_env(env, episode)
        self._begin(np.array([env]))

    # -- the waypoint oracle ------------------------------------------------------------------
    def oracle_targets(self) -> np.ndarray:
        """(E, 81) bool: the waypoint oracle's choices at the current decision, for imitation
        (a soft target over the ties) and as a reference agent.

        Privileged: among the waypoints the agent's own navigability mask allows (those of the
        last :meth:`observe`), the ones whose navigation-graph node is geodesically nearest the
        goal; STOP exactly when the agent stands on the goal node. A waypoint off the graph
        (inside furniture, beyond the walls) is never chosen. Where no allowed waypoint lands on
        the graph, every allowed move is a choice (the planner then explores).

        With ``probe_goal`` the oracle STOPs only on its second arrival at the goal. On the first
        it steps to a neighbour node of the goal (the one straight ahead where that is allowed)
        and then walks back. One observation barely tells the goal from a node 1 m away, while
        comparing the two does (``goal_cues``), and an oracle that STOPs on arrival never shows
        the policy that comparison."""
        out = np.zeros((self.num_envs, NUM_WAYPOINTS), dtype=bool)
        pose = self.core.map_pose()
        index = np.arange(NUM_WAYPOINTS)
        for e in range(self.num_envs):
            entry, res = self.core.entry(e), self.core.resolved[e]
            hops = self.core._hops[e]
            g = entry.graph
            here = self.core.local_node(e)
            on_goal = here == res.goal_node
            if on_goal and not (self.config.probe_goal and self.goal_arrivals[e] < 2):
                out[e, STOP_INDEX] = True
                continue
            lattice = self._lattices[e]
            allowed = lattice_mask(lattice) if lattice is not None else np.ones(NUM_WAYPOINTS, dtype=bool)
            allowed[STOP_INDEX] = False
            if not allowed.any():  # the map shows no way out: STOP is the policy's only choice too
                out[e, STOP_INDEX] = True
                continue
            cost = np.full(NUM_WAYPOINTS, np.iinfo(np.int32).max, dtype=np.int64)
            candidates = index[allowed]
            nodes = g.nodes_at(waypoint_positions(candidates, tuple(pose[e]), g.grid_size))
            ok = nodes >= 0
            ok[ok] = hops[nodes[ok]] >= 0  # on the graph and connected to the goal
            if on_goal:  # the probe: a neighbour of the goal, straight ahead where allowed
                ok[ok] = hops[nodes[ok]] == 1
                if not ok.any():  # no neighbour within reach: STOP after all
                    out[e, STOP_INDEX] = True
                    continue
                ahead = ok & (candidates == AHEAD_INDEX)
                out[e, candidates[ahead if ahead.any() else ok]] = True
                continue
            cost[candidates[ok]] = hops[nodes[ok]]
            best = cost.min()
            out[e] = (cost == best) & allowed if best < np.iinfo(np.int32).max else allowed
        return out

    def oracle_waypoints(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """(E,) one oracle waypoint per env: the first of the ties, or a random one with ``rng``."""
        targets = self.oracle_targets()
        if rng is None:
            return targets.argmax(axis=1)
        return np.array([rng.choice(np.flatnonzero(row)) for row in targets], dtype=np.int64)

    def goal_greedy_waypoints(self, goal: np.ndarray | None = None) -> np.ndarray:
        """(E,) the allowed waypoint nearest in a straight line to where the goal is, or STOP (the
        centre) when the goal is nearer than any allowed waypoint. ``goal`` (E, 3) is a goal vector
        as :meth:`BatchedNavEnv.goal_vectors` gives it (default: the true one, a privileged
        reference agent; a goal head's prediction instead measures how well the network localises
        the sound). Uses the navigability masks of the last :meth:`observe`."""
        goal = self.core.goal_vectors() if goal is None else np.asarray(goal, dtype=np.float64)
        bearing = np.arctan2(goal[:, 1], goal[:, 0])
        dist = np.expm1(np.clip(goal[:, 2], 0.0, 10.0))
        target = np.column_stack([dist * np.cos(bearing), dist * np.sin(bearing)])  # (ahead, left) [m]
        offsets = self.config.planner.grid_size * np.array(
            [waypoint_offset(i) for i in range(NUM_WAYPOINTS)], dtype=np.float64
        )
        cost = np.linalg.norm(offsets[None] - target[:, None], axis=2)
        for e in range(self.num_envs):
            lattice = self._lattices[e]
            allowed = lattice_mask(lattice) if lattice is not None else np.ones(NUM_WAYPOINTS, dtype=bool)
            allowed[STOP_INDEX] = True
            cost[e, ~allowed] = np.inf
        return cost.argmin(axis=1)

    # -- one decision -------------------------------------------------------------------------
    def step(self, waypoints: np.ndarray, active: np.ndarray | None = None):
        """Execute one waypoint per env (only the ``active`` ones, when given). Returns obs,
        reward, done, infos (``metrics`` and ``episode`` of finished episodes, ``low_steps``)."""
        waypoints = np.asarray(waypoints, dtype=np.int64).reshape(self.num_envs)
        E = self.num_envs
        active = np.ones(E, dtype=bool) if active is None else np.asarray(active, dtype=bool).copy()
        if ((waypoints[active] < 0) | (waypoints[active] > 80)).any():
            raise ValueError(f"waypoints must be in 0..80, got {waypoints.tolist()}")
        poses = self.core.odom_pose()
        for env in np.nonzero(active)[0].tolist():
            self.planners[env].set_waypoint(int(waypoints[env]), tuple(poses[env]), self._lattices[env])
        reward = np.zeros(E, dtype=np.float64)
        done = np.zeros(E, dtype=bool)
        low_steps = np.zeros(E, dtype=np.int64)
        infos: dict = {"metrics": {}, "episode": {}, "trajectory": {}, "actions": {}}
        while active.any():
            actions = np.full(E, -1, dtype=np.int64)
            last = np.zeros(E, dtype=bool)
            poses = self.core.odom_pose()
            for env in np.nonzero(active)[0].tolist():
                plan = self.planners[env].step(self.maps[env], tuple(poses[env]))
                if plan.action is None:
                    active[env] = False
                    continue
                actions[env] = plan.action
                last[env] = plan.done  # STOP, or a random action for an unreachable waypoint
            moving = actions >= 0
            if not moving.any():
                break
            obs, r, term, trunc, step_info = self.core.step(np.where(moving, actions, STOP), active=moving)
            reward += np.where(moving, r, 0.0)
            low_steps += moving
            ended = moving & (term | trunc)
            for env in np.nonzero(ended)[0].tolist():
                done[env] = True
                infos["metrics"][env] = step_info["metrics"][env]
                infos["episode"][env] = step_info["episode"][env]
                infos["trajectory"][env] = step_info["trajectory"][env]
                infos["actions"][env] = step_info["actions"][env]
            cont = moving & ~ended
            if cont.any():
                idx = np.nonzero(cont)[0]
                self._perceive(idx, obs["depth"][idx, ..., 0], obs["pose"][idx].astype(np.float64))
            active &= ~ended & ~last
        self.decisions += 1
        infos["low_steps"] = low_steps
        if self.autoreset and done.any():
            idx = np.nonzero(done)[0]
            for env in idx.tolist():
                self.core.reset_env(env)
            self._begin(idx)
        return self.observe(), reward.astype(np.float32), done, infos


class LowLevelEnv:
    """AV-NAV's environment: one low-level action per step, depth + spectrogram observations."""

    def __init__(
        self,
        library: SceneLibrary,
        episodes: EpisodeSampler | Sequence[Episode],
        num_envs: int,
        reward: RewardConfig | None = None,
        max_steps: int = 500,
        audio: AudioRenderer | None = None,
        augmenter: SoundAugmenter | None = None,
        alternatives: bool = False,
        autoreset: bool = True,
        depth_cache: int = 8192,
        oracle_labels: bool = False,
        goal_labels: bool = False,
    ) -> None:
        self.audio = AugmentedAudio(audio or AudioRenderer(), augmenter)
        self.alternatives = alternatives
        self.oracle_labels = oracle_labels  # observations carry "oracle": the shortest-path actions (imitation)
        self.goal_labels = goal_labels  # observations carry "goal": the goal head's target
        self.core = BatchedNavEnv(
            library,
            episodes,
            num_envs,
            EnvConfig(
                observations=("depth", "spectrogram"),
                reward=reward or RewardConfig(1.0),
                max_steps=max_steps,
                depth_cache_size=depth_cache,
            ),
            audio=self.audio,
            autoreset=autoreset,
        )
        self.num_envs = num_envs

    def _with_alternatives(self, obs: dict) -> dict:
        obs = {"depth": obs["depth"], "spectrogram": obs["spectrogram"]}
        if self.oracle_labels:
            obs["oracle"] = self.core.oracle_action_sets()
            obs["arrival"] = arrival_flags(self.core)
        if self.goal_labels:
            obs["goal"] = self.core.goal_vectors()
        if self.alternatives:
            pose = self.core.map_pose()
            obs["alt_spectrogram"] = np.stack(
                [
                    self.audio.alternative_spectrogram(
                        e, self.core.entry(e), pose[e, :2], float(pose[e, 2]), int(self.core.steps[e])
                    )
                    for e in range(self.num_envs)
                ]
            )
        return obs

    def reset(self, episodes: Sequence[Episode] | None = None) -> dict[str, np.ndarray]:
        return self._with_alternatives(self.core.reset(episodes))

    def reset_one(self, env: int, episode: Episode | None = None) -> None:
        self.core.reset_env(env, episode)

    def observe(self) -> dict[str, np.ndarray]:
        return self._with_alternatives(self.core.observe())

    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        obs, r, term, trunc, info = self.core.step(actions, active)
        info["low_steps"] = np.ones(self.num_envs, dtype=np.int64) if active is None else np.asarray(active, int)
        return self._with_alternatives(obs), r, term | trunc, info


__all__ = ["AugmentedAudio", "LowLevelEnv", "WaypointEnv", "WaypointEnvConfig", "pool_max"]
