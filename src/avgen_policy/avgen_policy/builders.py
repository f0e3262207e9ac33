"""Turning an AgentConfig into the objects of a run: scenes, policy, environments. Training,
evaluation, benchmarks and the policy node all build through here, so they agree."""

from __future__ import annotations

from collections.abc import Sequence

from avgen_planner.planner import PlannerConfig
from avgen_policy.augment import SoundAugmenter
from avgen_policy.config import AgentConfig
from avgen_policy.networks import POLICIES, RecurrentPolicy
from avgen_policy.waypoint_env import LowLevelEnv, WaypointEnv, WaypointEnvConfig
from avgen_sim import sounds
from avgen_sim.audio import AudioRenderer
from avgen_sim.env import RewardConfig
from avgen_sim.episodes import Episode, EpisodeSampler, extra_train_home_ids, scene_ids
from avgen_sim.navgraph import NavGraphConfig
from avgen_sim.sounds import SoundBank
from avgen_sim.world import SceneLibrary


def build_library(config: AgentConfig) -> SceneLibrary:
    return SceneLibrary(nav=NavGraphConfig(grid_size=config.env.grid_size))


def build_policy(config: AgentConfig) -> RecurrentPolicy:
    cls = POLICIES[config.agent]
    if config.agent == "av_gen":
        a = config.afso
        return cls(config.model, a.head_hidden, a.head_out, a.projection_head)
    return cls(config.model)


def reward_of(config: AgentConfig) -> RewardConfig:
    e = config.env
    return RewardConfig(
        e.success_reward, e.distance_reward_scale, e.slack_reward, e.wrong_stop_reward, e.wrong_stop_distance_scale
    )


def waypoint_env_config(config: AgentConfig) -> WaypointEnvConfig:
    e = config.env
    return WaypointEnvConfig(
        planner=PlannerConfig(grid_size=e.grid_size),
        reward=reward_of(config),
        max_steps=e.max_steps,
        map_crop=e.map_crop,
        map_pool=e.map_pool,
        depth_cache=e.depth_cache,
        probe_goal=config.imitation.probe_goal,
    )


def training_sampler(config: AgentConfig, library: SceneLibrary, seed: int) -> EpisodeSampler:
    ids = scene_ids(config.env.scene_split)[: config.env.num_scenes] + extra_train_home_ids(config.env.extra_homes)
    return EpisodeSampler(
        library,
        ids,
        sounds.split_ids("train"),
        seed=seed,
        max_steps=config.env.max_steps,
        max_geodesic=config.env.max_geodesic,
        min_geodesic=config.env.min_geodesic,
    )


def build_env(
    config: AgentConfig,
    library: SceneLibrary,
    episodes: EpisodeSampler | Sequence[Episode],
    num_envs: int,
    seed: int = 0,
    training: bool = True,
    bank: SoundBank | None = None,
    autoreset: bool = True,
):
    """The agent's environment. Training adds sound augmentation and AFSO alternatives as the
    config asks; evaluation hears the episodes' own sounds."""
    audio = AudioRenderer(bank, onset_mode=config.env.onset_mode)
    augmenter = None
    alternatives = training and config.afso.enabled
    if training and (config.augment.active or alternatives):
        augmenter = SoundAugmenter(audio.bank, sounds.split_ids("train"), config.augment, seed=seed + 17)
    if config.agent == "av_nav":
        return LowLevelEnv(
            library,
            episodes,
            num_envs,
            reward_of(config),
            config.env.max_steps,
            audio,
            augmenter,
            alternatives,
            autoreset,
            config.env.depth_cache,
            oracle_labels=training and config.imitation.updates > 0,
            goal_labels=training and config.model.goal_head,
        )
    return WaypointEnv(
        library,
        episodes,
        num_envs,
        waypoint_env_config(config),
        audio,
        augmenter,
        alternatives,
        autoreset,
        oracle_labels=training and config.imitation.updates > 0,
        goal_labels=training and config.model.goal_head,
    )
