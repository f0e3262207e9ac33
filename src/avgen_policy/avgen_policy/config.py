"""Agent configurations: one YAML per agent and ablation, each with ``paper`` and ``cpu`` presets.

A YAML file holds ``agent`` (av_nav | av_wan | av_gen), ``base`` (sections of
:class:`AgentConfig`) and ``presets`` (overrides per preset); ``inherits: <name>`` starts from
another file (the ablations inherit av_gen). Validation is strict and early: an unknown key or a
wrong type fails naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from avgen_common.config import ConfigError, from_dict, load_yaml
from avgen_policy.augment import AugmentConfig
from avgen_policy.devices import check_spec

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
PRESETS = ("paper", "cpu")


# The sections of the training config live here, not beside the torch code that uses them, so
# that reading and checking a config (every command's first step) does not import torch.


@dataclass(frozen=True)
class ModelConfig:
    hidden: int = 512  # GRU state and the size of every branch's features
    audio_channels: tuple[int, int, int] = (32, 64, 32)  # AV-WaN: last conv 32
    map_size: int = 200  # side of the geometric crop fed to the CNN (after pooling)
    map_pool: int = 1  # the 200 x 200 crop is max-pooled by this factor first (cpu preset: 2)
    acoustic_crop: int = 20
    spectrogram_shape: tuple[int, int] = (65, 26)  # (65, 69) at 44.1 kHz
    depth_shape: tuple[int, int] = (128, 128)
    depth_max: float = 10.0
    stop_bias: float = -1.5  # initial logit offset of STOP: an untrained agent explores before it stops
    spectrogram_scale: float = 10.0  # log1p|STFT| of our sounds has std ~0.1: scaled to ~unit inputs
    # The audio encoder's input. False: the observation, log1p of the pooled |STFT| (SoundSpaces'),
    # times spectrogram_scale; our magnitudes are mostly far below 1, where log1p is linear, so the
    # interaural level difference of a bin shrinks with its level. True: log(|STFT| + floor),
    # standardised (:func:`networks.prepare_spectrogram`; spectrogram_scale is then unused); the
    # observation itself is unchanged.
    spectrogram_log: bool = False
    # An auxiliary head on the GRU state that predicts where the goal is (cos, sin of its bearing and
    # log(1 + metres), :meth:`BatchedNavEnv.goal_vectors`): a dense, supervised signal at every step
    # that makes the memory localise the sound over steps (cpu recipe; the thesis has none).
    goal_head: bool = False
    # How a waypoint agent picks its waypoint when it acts (evaluate, policy_node; training rollouts
    # always sample at 1): 0 the argmax of the masked logits; T > 0 draws from softmax(logits / T).
    # A deterministic recurrent policy falls into loops (round the goal, without the STOP); a
    # low temperature breaks them (docs/presets.md). AV-NAV always samples at 1, as the thesis.
    act_temperature: float = 0.0
    # Added to STOP's logit when a waypoint agent acts (before the temperature; training rollouts
    # never): below 0 the agent needs more certainty to STOP. Most failures of the imitated agents
    # are STOPs short of the goal; chosen on val_unheard at ship time (docs/presets.md).
    act_stop_offset: float = 0.0

    def __post_init__(self) -> None:
        if not self.act_temperature >= 0.0:
            raise ValueError(f"act_temperature must be 0 (the argmax) or positive, got {self.act_temperature}")
        if not math.isfinite(self.act_stop_offset):
            raise ValueError(f"act_stop_offset must be a finite number, got {self.act_stop_offset}")


@dataclass(frozen=True)
class PPOConfig:
    num_envs: int = 5
    num_steps: int = 150
    epochs: int = 4
    minibatches: int = 1
    lr: float = 2.5e-4
    clip: float = 0.1
    value_coef: float = 0.5
    entropy_coef: float = 0.02  # AV-NAV: 0.20
    max_grad_norm: float = 0.5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    adam_eps: float = 1e-5
    updates: int = 10000
    linear_decay: bool = True
    lr_floor: float = 0.0  # the decay stops at this share of lr and clip (0: down to 0, as ss_baselines)
    goal_coef: float = 0.0  # weight of the goal head's loss (needs model.goal_head; the thesis has none)
    clipped_value_loss: bool = True
    normalize_advantages: bool = True

    def __post_init__(self) -> None:
        if self.num_envs % self.minibatches:
            raise ValueError(f"num_envs ({self.num_envs}) must be divisible by minibatches ({self.minibatches})")


@dataclass(frozen=True)
class AFSOConfig:
    enabled: bool = True
    weight: float = 0.1  # w in the total loss
    temperature: float = 0.07
    batch: int = 256  # N audio pairs per update
    projection_head: bool = True  # False: the loss acts on the encoder features directly
    batch_sampling: bool = True  # False: every step of the PPO batch is paired (thesis 3.4.4)
    head_hidden: int = 256
    head_out: int = 128


@dataclass(frozen=True)
class ImitationConfig:
    updates: int = 0  # imitation updates at the start of the run (0: pure PPO, the thesis)
    beta_start: float = 1.0  # share of rollout actions the oracle takes at update 0
    beta_end: float = 0.0
    beta_updates: int = 0  # updates over which beta falls (0: all of ``updates``)
    # Earlier rollouts trained on again after every imitation update, one pass each (DAgger's
    # aggregated data set, bounded): collection is what costs here, not the network.
    replay: int = 0
    # The label loss at decisions on the goal node or a neighbour of it counts this many times (1: as
    # every other). Most failures of the imitated agents end there: a STOP one node short, or no STOP
    # on arrival (docs/presets.md: measured, left at 1).
    arrival_weight: float = 1.0
    # The oracle confirms the goal before it STOPs: on its first arrival it steps to a neighbour of
    # the goal and back, and STOPs on the second (:meth:`WaypointEnv.oracle_targets`). The waypoint
    # agents only: AV-NAV's labels are its shortest-path actions.
    probe_goal: bool = False

    def __post_init__(self) -> None:
        if not (self.arrival_weight > 0 and math.isfinite(self.arrival_weight)):
            raise ValueError(f"imitation.arrival_weight must be a finite number above 0, got {self.arrival_weight}")
        for name in ("beta_start", "beta_end"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"imitation.{name} must be in 0..1, got {getattr(self, name)}")
        if self.updates < 0 or self.beta_updates < 0 or self.replay < 0:
            raise ValueError("imitation.updates, imitation.beta_updates and imitation.replay must be at least 0")

    def active(self, update: int) -> bool:
        return update < self.updates

    def beta(self, update: int) -> float:
        """The oracle's share of the rollout's actions at ``update``."""
        span = self.beta_updates or self.updates
        frac = min(1.0, update / span) if span else 1.0
        return self.beta_start + (self.beta_end - self.beta_start) * frac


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
    # Every N updates a copy of the checkpoint stays, as snapshots/u<update>.pt (0: none): the run
    # validates on few episodes, so the model to ship is chosen afterwards on more
    # (``ship_model --checkpoint FILE --selected-by``).
    keep_every: int = 0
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
    # Start from these weights instead of random ones (a fine-tune): a checkpoint file, or a shipped
    # model's name or file with ``init_member`` picking one of its ensemble's members. The weights
    # must fit the run's model section; optimiser, schedules and counters start afresh.
    init: str = ""
    init_member: int = 0

    def __post_init__(self) -> None:
        if self.init_member < 0:
            raise ValueError(f"init_member must be at least 0, got {self.init_member}")
        if self.init_member and not self.init:
            raise ValueError(f"init_member {self.init_member} needs train.init (the ensemble to take it from)")
        if self.nproc < 1:
            raise ValueError(f"nproc must be at least 1, got {self.nproc}")
        if self.keep_every < 0:
            raise ValueError(f"keep_every must be at least 0 (0: no snapshots), got {self.keep_every}")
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
        if self.model.act_stop_offset and self.agent == "av_nav":
            raise ValueError("model.act_stop_offset is for the waypoint agents (av_wan, av_gen): AV-NAV samples at 1")
        if self.imitation.probe_goal and self.agent == "av_nav":
            raise ValueError("imitation.probe_goal needs a waypoint agent (av_wan, av_gen): AV-NAV imitates actions")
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
