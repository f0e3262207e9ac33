"""A policy acting: tensors in, actions out, the GRU state carried and reset per episode.

One class for training rollouts (sampling), evaluation and the policy node. Outside training
AV-NAV samples, as SoundSpaces evaluates; AV-WaN / AV-GeN take the argmax or sample at their
model's low ``act_temperature`` (:func:`acting`).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.distributions import Categorical

from avgen_policy.networks import TRAINING_KEYS, RecurrentPolicy


def to_tensors(obs: dict[str, np.ndarray], device: torch.device | None = None) -> dict[str, torch.Tensor]:
    """The policy's inputs (on ``device``): everything but what only training has (:data:`TRAINING_KEYS`)."""
    return {k: torch.from_numpy(np.ascontiguousarray(v)).to(device) for k, v in obs.items() if k not in TRAINING_KEYS}


def device_of(policy: torch.nn.Module) -> torch.device:
    return next(policy.parameters()).device


class Agent:
    def __init__(
        self,
        policy: RecurrentPolicy,
        num_envs: int,
        deterministic: bool = False,
        seed: int = 0,
        temperature: float = 1.0,
        stop_offset: float = 0.0,
    ) -> None:
        if not temperature > 0.0:
            raise ValueError(f"temperature must be positive (deterministic=True is the argmax), got {temperature}")
        if not math.isfinite(stop_offset):
            raise ValueError(f"stop_offset must be a finite number, got {stop_offset}")
        if stop_offset and getattr(policy, "stop_action", None) is None:
            raise ValueError("stop_offset needs a policy with a STOP action (stop_action)")
        self.stop_offset = float(stop_offset)
        self.policy = policy
        self.deterministic = deterministic
        self.temperature = float(temperature)
        self.generator = torch.Generator().manual_seed(seed)
        self.reset(num_envs)

    def reset(self, num_envs: int) -> None:
        self.device = device_of(self.policy)
        self.state = self.policy.initial_state(num_envs).to(self.device)
        self.masks = torch.zeros(num_envs, device=self.device)  # the first step of every env starts an episode

    def episode_ended(self, done: np.ndarray) -> None:
        """Mark envs whose episode ended: their state is cleared at the next step."""
        self.masks = torch.from_numpy(1.0 - np.asarray(done, dtype=np.float32)).to(self.device)

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Actions, their log-probabilities and the values for a batch of observations."""
        logits, values, self.state, _ = self.policy(to_tensors(obs, self.device), self.state, self.masks)
        self.masks = torch.ones_like(self.masks)
        if self.stop_offset:  # acting only: the offset is the model's act_stop_offset
            logits = logits.clone()
            logits[:, self.policy.stop_action] += self.stop_offset
        dist = Categorical(logits=logits if self.temperature == 1.0 else logits / self.temperature)
        if self.deterministic:
            actions = logits.argmax(dim=-1)
        else:  # the draws come from a CPU generator: the same actions on any device
            u = torch.rand(logits.shape[0], generator=self.generator).to(self.device)
            cdf = dist.probs.cumsum(dim=-1)
            actions = (u[:, None] > cdf).sum(dim=-1).clamp_max(logits.shape[-1] - 1)
        return actions.cpu().numpy(), dist.log_prob(actions).cpu().numpy(), values.cpu().numpy()


def acting(config, temperature: float | None = None, stop_offset: float | None = None) -> dict:
    """How an agent of ``config`` acts outside training, as keyword arguments of :class:`Agent`:
    AV-NAV samples at 1; a waypoint agent takes the argmax, or samples at ``temperature``
    (default: the model's ``model.act_temperature``; 0 is the argmax), after adding
    ``stop_offset`` (default: ``model.act_stop_offset``) to STOP's logit."""
    if config.agent == "av_nav":
        return {"deterministic": False, "temperature": 1.0}
    t = config.model.act_temperature if temperature is None else float(temperature)
    if not t >= 0.0:
        raise ValueError(f"temperature must be 0 (the argmax) or positive, got {t}")
    b = config.model.act_stop_offset if stop_offset is None else float(stop_offset)
    if not math.isfinite(b):
        raise ValueError(f"stop offset must be a finite number, got {b}")
    how = {"deterministic": True, "temperature": 1.0} if t == 0.0 else {"deterministic": False, "temperature": t}
    return {**how, "stop_offset": b}
