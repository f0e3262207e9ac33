"""The policy as policy_node runs it, ROS-free: the latest sensor data in, a decision out.

It rebuilds exactly the observation the training environments give the network - the shared
spectrogram of the audio, the egocentric crops of the occupancy and acoustic maps (rebuilt from
their messages, which carry the maps losslessly), the planner's navigability mask - keeps the
GRU state across the decisions of an episode and resets it for a new one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avgen_perception.acoustic_map import AcousticMap, AcousticMapConfig
from avgen_perception.occupancy import OccupancyMap
from avgen_planner.planner import STOP_INDEX, waypoint_offset, waypoint_position
from avgen_policy.agent import Agent, acting
from avgen_policy.checkpoint import load_policy
from avgen_policy.waypoint_env import pool_max
from avgen_sim.features import spectrogram


@dataclass
class Decision:
    index: int  # waypoint index (AV-WaN / AV-GeN) or low-level action (AV-NAV)
    target: np.ndarray | None = None  # waypoint position in odom
    offset: tuple[int, int] | None = None
    stop: bool = False


class PolicyRunner:
    def __init__(self, checkpoint: str, seed: int = 0, device: str = "cpu") -> None:
        self.policy, self.config, _ = load_policy(checkpoint, device=device)
        self.kind = self.config.agent
        self.waypoints = self.kind != "av_nav"
        self.agent = Agent(self.policy, 1, seed=seed, **acting(self.config))
        self.seed = seed
        self.episode: str | None = None

    def new_episode(self, episode_id: str) -> None:
        """Reset the GRU state (and AV-NAV's sampling stream) for a new episode."""
        self.episode = episode_id
        self.agent = Agent(self.policy, 1, seed=self.seed, **acting(self.config))

    def observation(
        self,
        audio: np.ndarray,
        pose: np.ndarray,
        occupancy: OccupancyMap | None = None,
        acoustic_values: np.ndarray | None = None,
        acoustic_resolution: float = 1.0,
        navigable: np.ndarray | None = None,
        depth: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        obs = {"spectrogram": spectrogram(audio)[None]}
        if not self.waypoints:
            obs["depth"] = np.asarray(depth, dtype=np.float32)[None, ..., None]
            return obs
        env = self.config.env
        crop = occupancy.egocentric_crop(tuple(pose), env.map_crop)
        obs["occupancy"] = pool_max(crop, env.map_pool)[None].astype(np.float32)
        amap = AcousticMap(AcousticMapConfig(resolution=acoustic_resolution, size=acoustic_values.shape[0]))
        amap.values[:] = acoustic_values
        obs["acoustic"] = amap.egocentric_crop(np.asarray(pose))[None]
        mask = np.asarray(navigable, dtype=bool).copy()
        mask[STOP_INDEX] = True
        obs["navigable"] = mask[None]
        return obs

    def decide(self, obs: dict[str, np.ndarray], pose: np.ndarray) -> Decision:
        action, _, _ = self.agent.act(obs)
        index = int(action[0])
        if not self.waypoints:
            return Decision(index, stop=index == 0)
        grid = self.config.env.grid_size
        return Decision(index, waypoint_position(index, tuple(pose), grid), waypoint_offset(index), index == STOP_INDEX)
