"""Agent configurations: one YAML per agent and ablation, each with ``paper`` and ``cpu`` presets.

A YAML file holds ``agent`` (av_nav | av_wan | av_gen), ``base`` (sections of
:class:`AgentConfig`) and ``presets`` (overrides per preset); ``inherits: <name>`` starts from
another file (the ablations inherit av_gen). Validation is strict and early: an unknown key or a
wrong type fails naming it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from avgen_common.config import ConfigError, from_dict, load_yaml
from avgen_policy.afso import AFSOConfig
from avgen_policy.augment import AugmentConfig
from avgen_policy.devices import check_spec
from avgen_policy.imitation import ImitationConfig
from avgen_policy.networks import ModelConfig
from avgen_policy.ppo import PPOConfig

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
PRESETS = ("paper", "cpu")


@dataclass(frozen=True)
class EnvSetup:
    scene_split: str = "train"
    num_scenes: int = 59  # the first N scenes of the split
    # Generated homes added to the train split's for training only (seeds from 10,000 up, never a val or
    # test home); 0 keeps the thesis' 59. A cpu-budget departure: see docs/presets.md.
    extra_homes: int = 0
    grid_size: float = 1.0
    onset_mode: Literal["steady", "soundspaces"] = "steady"
    max_steps: int = 500
    max_geodesic: float = 0.0  # training episodes no longer than this [m] (0: no cap); a cpu-budget curriculum
    min_geodesic: float = 4.0  # training episodes longer than this [m]; 4.0 is the benchmark's rule
    success_reward: float = 10.0
    distance_reward_scale: float = 0.25  # AV-NAV 1.0
    slack_reward: float = -0.01
    wrong_stop_reward: float = 0.0  # SoundSpaces: 0 (a STOP away from the goal just ends the episode)
    wrong_stop_distance_scale: float = 0.0  # SoundSpaces: 0; per metre still to go at a wrong STOP
    map_crop: int = 200  # geometric crop side [cells of 0.1 m]
    map_pool: int = 1  # max-pool factor before the network (cpu preset: 3 -> 64 x 64)
    # Depth images cached per process (64 KB each, allocated as used): the 59 training scenes have about
    # 26,000 (node, heading) poses, so a run renders each once.
    depth_cache: int = 32768

    def __post_init__(self) -> None:
        if self.extra_homes < 0:
            raise ValueError(f"extra_homes must be at least 0, got {self.extra_homes}")
        if self.extra_homes and self.scene_split != "train":
            raise ValueError(f"extra_homes adds training homes: it needs scene_split train, not {self.scene_split!r}")
        if self.min_geodesic < 0:
            raise ValueError(f"min_geodesic must be at least 0, got {self.min_geodesic}")
        if 0 < self.max_geodesic <= self.min_geodesic:
            raise ValueError(
                f"max_geodesic ({self.max_geodesic}) must exceed min_geodesic ({self.min_geodesic}), or be 0 (no cap)"
            )


@dataclass(frozen=True)
class LoopConfig:
    seed: int = 0
    threads: int = 1  # torch threads per process
    val_every: int = 100  # updates between validations on val_unheard
    val_episodes: int = 100
    checkpoint_every: int = 25  # updates
    max_minutes: float = 0.0  # wall-clock budget (0: none); the run stops cleanly when it is spent
    # Data-parallel processes (DD-PPO), each stepping ppo.num_envs envs: a preset sized for a machine says
    # how many of its cores one run uses; ``train --nproc N`` overrides it.
    nproc: int = 1
    # Where the network runs (the simulation stays on the CPU): auto (this process's GPU where CUDA is
    # available, else the CPU), cpu, cuda or cuda:N. :mod:`avgen_policy.devices`.
    device: str = "auto"
    # The simulation's kernels (:mod:`avgen_sim.kernels`): auto (the AVGEN_KERNELS environment variable,
    # compiled where it is unset), compiled (Numba) or reference (the NumPy reference path).
    kernels: Literal["auto", "compiled", "reference"] = "auto"

    def __post_init__(self) -> None:
        if self.nproc < 1:
            raise ValueError(f"nproc must be at least 1, got {self.nproc}")
        check_spec(self.device)


@dataclass(frozen=True)
class AgentConfig:
    agent: Literal["av_nav", "av_wan", "av_gen"]
    name: str = ""
    env: EnvSetup = field(default_factory=EnvSetup)
    model: ModelConfig = field(default_factory=ModelConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    afso: AFSOConfig = field(default_factory=lambda: AFSOConfig(enabled=False))
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    train: LoopConfig = field(default_factory=LoopConfig)

    def __post_init__(self) -> None:
        if self.ppo.goal_coef > 0 and not self.model.goal_head:
            raise ValueError("ppo.goal_coef > 0 needs model.goal_head: true (the head it trains)")
        if self.afso.enabled and self.agent != "av_gen":
            raise ValueError("afso.enabled needs agent av_gen (the projection head lives there)")
        if self.env.map_crop // self.env.map_pool != self.model.map_size:
            raise ValueError(
                f"model.map_size ({self.model.map_size}) must equal env.map_crop / env.map_pool "
                f"({self.env.map_crop} / {self.env.map_pool})"
            )


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def available() -> list[str]:
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def raw_config(name_or_path: str, preset: str, _seen: tuple = ()) -> dict:
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = CONFIG_DIR / f"{name_or_path}.yaml"
        if not path.exists():
            raise ConfigError(f"unknown config '{name_or_path}' (available: {', '.join(available())}, or a YAML path)")
    doc = load_yaml(path)
    unknown = sorted(set(doc) - {"agent", "inherits", "description", "base", "presets"})
    if unknown:
        raise ConfigError(f"{path}: unknown key '{unknown[0]}' (known: agent, inherits, description, base, presets)")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset '{preset}' (one of {', '.join(PRESETS)})")
    data: dict = {}
    if "inherits" in doc:
        if doc["inherits"] in _seen:
            raise ConfigError(f"{path}: inherits itself through {doc['inherits']}")
        data = raw_config(str(doc["inherits"]), preset, (*_seen, path.stem))
    if "agent" in doc:
        data["agent"] = doc["agent"]
    data = _merge(data, doc.get("base") or {})
    presets = doc.get("presets") or {}
    if not isinstance(presets, dict) or not set(presets) <= set(PRESETS):
        raise ConfigError(f"{path}: presets must be a mapping with keys among {', '.join(PRESETS)}")
    data = _merge(data, presets.get(preset) or {})
    data["name"] = path.stem
    return data


def load_config(name_or_path: str, preset: str = "cpu", overrides: dict | None = None) -> AgentConfig:
    """The validated config of a named agent / ablation (or a YAML file) under a preset."""
    data = _merge(raw_config(name_or_path, preset), overrides or {})
    if "agent" not in data:
        raise ConfigError(f"config '{name_or_path}' does not say which agent it is (missing key 'agent')")
    return from_dict(AgentConfig, data)
