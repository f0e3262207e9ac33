"""The simulator as sim_node runs it, ROS-free: one agent, episodes on request, a global step
counter that is the sim time (one step = one second of audio).

Every observation of step k carries stamp k (seconds); an action is applied only if it answers
the current stamp, so a late or duplicated action never moves the agent twice. The same
environment core (:class:`avgen_sim.env.BatchedNavEnv`) and audio renderer as training.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from avgen_sim import sounds
from avgen_sim.audio import AudioRenderer
from avgen_sim.env import BatchedNavEnv, EnvConfig, RewardConfig
from avgen_sim.episodes import MAX_STEPS, Episode, EpisodeSampler, load_split, scene_ids
from avgen_sim.errors import AvgenError, EpisodeError
from avgen_sim.navgraph import NavGraphConfig
from avgen_sim.sounds import SoundBank
from avgen_sim.world import SceneLibrary

MODES = {"benchmark": 0, "random": 1, "custom": 2}


@dataclass(frozen=True)
class SimConfig:
    grid_size: float = 1.0  # metres between nodes of the navigation graph (one MOVE_FORWARD)
    onset_mode: str = "steady"  # "steady": a sound playing in a loop; "soundspaces": each second convolved anew
    max_steps: int = MAX_STEPS  # low-level actions per episode before it fails (500 as SoundSpaces)
    sample_rate: int = 16000  # Hz of the binaural audio published on /avgen/audio
    sound_folder: str = ""  # extra sounds (WAV / FLAC / OGG); their ids are paths relative to it
    map_wall_height: float = 2.5  # metres: walls of a map_server map are extruded this high
    brir_cache: int = 512  # BRIRs kept (with folded spectra 256 KB each at 16 kHz: 128 MB; one episode's poses)
    audio_cache: int = 512  # rendered audio steps kept (128 KB each at 16 kHz: 64 MB)

    STARTUP_ONLY = (
        "grid_size",
        "onset_mode",
        "sample_rate",
        "sound_folder",
        "map_wall_height",
        "brir_cache",
        "audio_cache",
    )
    """Fields that shape the scene library, sound bank and renderer built at start-up."""

    def __post_init__(self) -> None:
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {self.max_steps}")
        for name in ("brir_cache", "audio_cache"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")


@dataclass
class Observation:
    stamp: float
    depth: np.ndarray  # (H, W) float32 metres
    audio: np.ndarray  # (2, N) float32
    pose: np.ndarray  # odom (x, y, yaw)
    map_pose: np.ndarray  # map frame (for visualisation)


@dataclass
class Status:
    episode_id: str = ""
    scene_id: str = ""
    sound_id: str = ""
    state: int = 0  # 0 running, 1 succeeded, 2 failed
    reason: str = ""
    step: int = 0
    max_steps: int = MAX_STEPS
    collisions: int = 0
    distance_to_goal: float = 0.0
    geodesic_start: float = 0.0
    oracle_actions: int = 0
    path_length: float = 0.0
    metrics: dict = field(default_factory=dict)
    actions: list[int] = field(default_factory=list)


class SimulationLoop:
    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = cfg = config or SimConfig()
        self.library = SceneLibrary(nav=NavGraphConfig(grid_size=cfg.grid_size), map_wall_height=cfg.map_wall_height)
        self.bank = SoundBank(cfg.sample_rate, folder=cfg.sound_folder or None)
        self.audio = AudioRenderer(
            self.bank, onset_mode=cfg.onset_mode, brir_cache=cfg.brir_cache, audio_cache=cfg.audio_cache
        )
        self.env: BatchedNavEnv | None = None
        self.stamp = 0.0  # sim time [s] of the current observation
        self.status = Status()
        self.trajectory: list[np.ndarray] = []
        self._observation: Observation | None = None

    def configure(self, config: SimConfig) -> None:
        """New settings while running (``ros2 param set``): ``max_steps`` applies from the next
        episode on; the :attr:`SimConfig.STARTUP_ONLY` fields cannot change."""
        fixed = [f for f in SimConfig.STARTUP_ONLY if getattr(config, f) != getattr(self.config, f)]
        if fixed:
            raise AvgenError(f"sim.{fixed[0]} is read at start-up only: restart the simulator to change it")
        self.config = config
        if self.env is not None:
            self.env.config = replace(self.env.config, max_steps=config.max_steps)

    # -- episodes -----------------------------------------------------------------------------
    def episode_for(
        self, mode: str, split: str = "", index: int = 0, seed: int = 0, map_yaml: str = "", sound: str = ""
    ) -> Episode:
        """The episode a ResetEpisode request describes (clear EpisodeError otherwise)."""
        if mode == "benchmark":
            episodes = load_split(split or "test_unheard")
            if not 0 <= index < len(episodes):
                raise EpisodeError(f"{split or 'test_unheard'} has episodes 0..{len(episodes) - 1}, not {index}")
            ep = episodes[index]
        elif mode == "random":
            scene_split, sound_split = ("train", "train")
            if split:
                from avgen_sim.episodes import EPISODE_SPLITS

                if split not in EPISODE_SPLITS:
                    raise EpisodeError(f"unknown split '{split}' (one of {', '.join(EPISODE_SPLITS)})")
                scene_split, sound_split, _ = EPISODE_SPLITS[split]
            sampler = EpisodeSampler(
                self.library,
                scene_ids(scene_split),
                sounds.split_ids(sound_split),
                seed=seed,
                max_steps=self.config.max_steps,
            )
            ep = sampler.sample()
        elif mode == "custom":
            from avgen_sim.world import home_id

            scene = map_yaml or home_id(int(seed) % 100000)
            pool = [sound] if sound else (self.bank.folder_ids or sounds.split_ids("test"))
            if sound and sound not in self.bank.ids() and sound not in self.bank.folder_ids:
                raise EpisodeError(f"unknown sound '{sound}' (a sound-bank id, or a file under the sound folder)")
            # A user's map need not be a benchmark home: any reachable goal at least two grid steps away.
            sampler = EpisodeSampler(
                self.library,
                [scene],
                pool,
                seed=seed,
                max_steps=self.config.max_steps,
                min_geodesic=1.5 * self.config.grid_size,
                min_ratio=0.0,
            )
            ep = sampler.sample()
        else:
            raise EpisodeError(f"unknown reset mode '{mode}' (benchmark, random or custom)")
        return ep

    def reset(self, episode: Episode) -> Observation:
        if self.env is None:
            self.env = BatchedNavEnv(
                self.library,
                [episode],
                1,
                EnvConfig(observations=("depth", "pose"), reward=RewardConfig(), max_steps=self.config.max_steps),
                audio=self.audio,
                autoreset=False,
            )
        res = self.env.reset_env(0, episode)
        self.stamp = float(np.floor(self.stamp)) + 1.0 if self._observation is not None else 0.0
        self.status = Status(
            episode.episode_id,
            episode.scene_id,
            episode.sound_id,
            0,
            "",
            0,
            int(self.env.max_steps[0]),
            0,
            float(self.env.distance[0]),
            float(self.env.geodesic_start[0]),
            int(self.env.oracle_actions[0]),
            0.0,
            {},
        )
        g = res.entry.graph
        self.trajectory = [g.positions[res.start_node].copy()]
        return self._observe()

    # -- stepping -----------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self.env is not None and self.status.state == 0

    def _observe(self) -> Observation:
        env = self.env
        obs = env.observe()
        map_pose = env.map_pose()[0]
        audio = self.audio.heard(0, map_pose[:2], float(map_pose[2]), int(env.steps[0]))
        self._observation = Observation(
            self.stamp, obs["depth"][0, ..., 0], audio, obs["pose"][0].astype(np.float64), map_pose
        )
        return self._observation

    @property
    def observation(self) -> Observation | None:
        return self._observation

    def act(self, action: int, stamp: float) -> Observation | None:
        """Apply ``action`` if it answers the current observation; returns the next observation,
        or None if the action was stale or the episode is over."""
        if not self.running:
            return None
        if abs(stamp - self.stamp) > 1e-6:
            return None  # not for this step: stale, or from the future
        if not 0 <= int(action) <= 3:
            raise AvgenError(f"action must be 0..3 (STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT), got {action}")
        _, _, term, trunc, info = self.env.step(np.array([int(action)]))
        self.stamp += 1.0
        env = self.env
        st = self.status
        st.step, st.collisions = int(env.steps[0]), int(env.collisions[0])
        st.distance_to_goal, st.path_length = float(env.distance[0]), float(env.path_length[0])
        st.actions.append(int(action))
        self.trajectory.append(env.map_pose()[0][:2].copy())
        if term[0] or trunc[0]:
            m = info["metrics"][0]
            st.metrics = m
            st.state = 1 if m["success"] else 2
            st.reason = "success" if m["success"] else ("wrong_stop" if term[0] else "max_steps")
        return self._observe()

    def abort(self, reason: str) -> None:
        if self.running:
            self.status.state, self.status.reason = 2, f"aborted: {reason}"
