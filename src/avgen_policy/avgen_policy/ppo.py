"""Recurrent PPO (Schulman et al. 2017) as ss_baselines trains AV-NAV / AV-WaN, plus AFSO.

- :class:`Rollout`: T steps of E environments, the GRU state at the start, episode masks.
- :func:`gae`: generalised advantage estimation (gamma, lambda), cut at episode ends.
- :func:`ppo_losses`: clipped surrogate, clipped value loss, entropy - the pieces, testable.
- :class:`PPO`: the update (epochs x minibatches of whole env sequences, normalised advantages,
  gradient clipping, linear decay of learning rate and clip), with the AFSO loss added for
  AV-GeN, and data-parallel training through ``torch.nn.parallel.DistributedDataParallel``
  (gloo on CPU, NCCL on GPUs) when ``torch.distributed`` is initialised.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.distributions import Categorical

from avgen_policy.afso import info_nce, sample_indices
from avgen_policy.config import AFSOConfig, PPOConfig
from avgen_policy.imitation import imitation_loss
from avgen_policy.networks import TRAINING_KEYS, RecurrentPolicy, prepare_spectrogram


class Rollout:
    """Storage of one rollout: obs (T + 1, E, ...), actions / log-probs / rewards / dones (T, E),
    values (T + 1, E), masks (T + 1, E) = 0 where a new episode starts."""

    def __init__(self, num_steps: int, num_envs: int, hidden: int) -> None:
        self.T, self.E = num_steps, num_envs
        self.obs: dict[str, np.ndarray] = {}
        self.actions = np.zeros((num_steps, num_envs), dtype=np.int64)
        self.log_probs = np.zeros((num_steps, num_envs), dtype=np.float32)
        self.rewards = np.zeros((num_steps, num_envs), dtype=np.float32)
        self.dones = np.zeros((num_steps, num_envs), dtype=np.float32)
        self.values = np.zeros((num_steps + 1, num_envs), dtype=np.float32)
        self.masks = np.ones((num_steps + 1, num_envs), dtype=np.float32)
        self.state0 = torch.zeros(1, num_envs, hidden)
        self.t = 0

    def start(self, obs: dict[str, np.ndarray], state: torch.Tensor, masks: np.ndarray) -> None:
        """Begin a rollout from the last observation / state of the previous one."""
        if not self.obs:
            self.obs = {k: np.zeros((self.T + 1, *v.shape), dtype=v.dtype) for k, v in obs.items()}
        for k, v in obs.items():
            self.obs[k][0] = v
        self.state0 = state.detach().clone()
        self.masks[0] = masks
        self.t = 0

    def add(self, action, log_prob, value, reward, done, next_obs) -> None:
        t = self.t
        self.actions[t], self.log_probs[t], self.values[t] = action, log_prob, value
        self.rewards[t], self.dones[t] = reward, done
        for k, v in next_obs.items():
            self.obs[k][t + 1] = v
        self.masks[t + 1] = 1.0 - np.asarray(done, dtype=np.float32)
        self.t += 1

    def copy(self) -> Rollout:
        """An independent copy (the trainer refills its one rollout in place every update)."""
        out = Rollout.__new__(Rollout)
        out.__dict__.update({k: v.copy() if isinstance(v, np.ndarray) else v for k, v in self.__dict__.items()})
        out.obs = {k: v.copy() for k, v in self.obs.items()}
        out.state0 = self.state0.clone()
        return out

    @property
    def full(self) -> bool:
        return self.t == self.T


def gae(
    rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, gamma: float, lam: float
) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and returns. rewards / dones (T, E), values (T + 1, E) (the last is the bootstrap)."""
    T = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float64)
    last = np.zeros(rewards.shape[1])
    for t in reversed(range(T)):
        keep = 1.0 - dones[t]
        delta = rewards[t] + gamma * values[t + 1] * keep - values[t]
        last = delta + gamma * lam * keep * last
        adv[t] = last
    return adv.astype(np.float32), (adv + values[:T]).astype(np.float32)


def explained_variance(values: np.ndarray, returns: np.ndarray) -> float:
    """How much of the variance of the returns the value estimates explain, as CleanRL logs it:
    ``1 - Var[returns - values] / Var[returns]`` over the batch (1: perfect, 0: no better than the
    batch's mean return, negative: worse than it); NaN when the returns do not vary."""
    y = np.asarray(returns, dtype=np.float64).ravel()
    var_y = np.var(y)
    if var_y == 0:
        return float("nan")
    return float(1.0 - np.var(y - np.asarray(values, dtype=np.float64).ravel()) / var_y)


def ppo_losses(
    new_log_probs: torch.Tensor,
    old_log_probs: torch.Tensor,
    advantages: torch.Tensor,
    values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    clip: float,
    clipped_value_loss: bool = True,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(policy loss, value loss), both means over the samples."""
    ratio = torch.exp(new_log_probs - old_log_probs)
    surrogate = torch.min(ratio * advantages, torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * advantages)
    policy_loss = -surrogate.mean()
    if clipped_value_loss:
        clipped = old_values + (values - old_values).clamp(-clip, clip)
        value_loss = 0.5 * torch.max((values - returns) ** 2, (clipped - returns) ** 2).mean()
    else:
        value_loss = 0.5 * ((values - returns) ** 2).mean()
    return policy_loss, value_loss


def goal_head_loss(prediction: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(loss, mean bearing error in degrees) of the goal head: squared error on (cos, sin, log
    distance), and how far the predicted bearing is off, the figure a user reads."""
    loss = ((prediction - target) ** 2).sum(dim=-1).mean()
    with torch.no_grad():
        err = torch.atan2(prediction[..., 1], prediction[..., 0]) - torch.atan2(target[..., 1], target[..., 0])
        err = torch.rad2deg(torch.atan2(torch.sin(err), torch.cos(err)).abs()).mean()
    return loss, err


def _distributed() -> bool:
    return dist.is_available() and dist.is_initialized()


def _global_mean_std(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    values = [x.sum().item(), (x * x).sum().item(), float(x.numel())]
    stats = torch.tensor(values, dtype=torch.float64, device=x.device)  # NCCL reduces CUDA tensors only
    if _distributed():
        dist.all_reduce(stats)
    mean = stats[0] / stats[2]
    var = (stats[1] / stats[2] - mean * mean).clamp_min(0.0)
    return mean.float(), var.sqrt().float()


class _TrainForward(nn.Module):
    """The whole training forward in one module call, so DistributedDataParallel sees every
    parameter used (policy, and for AV-GeN the audio encoder on alternatives + projection head)."""

    def __init__(self, policy: RecurrentPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, obs, state, masks, afso_index=None, alt=None, with_goal=False):
        logits, values, audio, *goal = self.policy.forward_sequence(obs, state, masks, with_goal=with_goal)
        goal = goal[0] if goal else None
        if afso_index is None:
            return logits, values, None, None, goal
        flat = audio.reshape(-1, audio.shape[-1])[afso_index]
        alt_features = self.policy.audio(prepare_spectrogram(alt, self.policy.config))
        head = getattr(self.policy, "project", lambda z: z)
        return logits, values, head(flat), head(alt_features), goal


class PPO:
    def __init__(
        self,
        policy: RecurrentPolicy,
        config: PPOConfig,
        afso: AFSOConfig | None = None,
        seed: int = 0,
        arrival_weight: float = 1.0,
    ) -> None:
        self.policy, self.config = policy, config
        self.arrival_weight = arrival_weight  # imitation.arrival_weight: the label loss at arrival
        self.afso = afso if afso is not None and afso.enabled else None
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr, eps=config.adam_eps)
        forward = _TrainForward(policy)
        self.device = next(policy.parameters()).device
        if _distributed():  # one device per process: CUDA gets its index, the CPU none
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.forward = nn.parallel.DistributedDataParallel(forward, device_ids=ids)
        else:
            self.forward = forward
        self.generator = torch.Generator().manual_seed(seed)
        self.update_count = 0

    def schedule(self, update: int) -> tuple[float, float]:
        """Learning rate and clip for update ``update``: linear decay over ``updates`` down to
        ``lr_floor`` of their start (a run that stops on its time budget, or a PPO phase after a
        warm start, would otherwise spend its last third at a learning rate near 0)."""
        cfg = self.config
        frac = 1.0 - update / max(1, cfg.updates) if cfg.linear_decay else 1.0
        frac = max(frac, cfg.lr_floor, 0.0)
        return cfg.lr * frac, cfg.clip * frac

    def update(self, rollout: Rollout, imitate: bool = False, replay: bool = False) -> dict[str, float]:
        """One PPO update on ``rollout``. With ``imitate`` the clipped surrogate is replaced by
        :func:`imitation_loss` against the teacher's choices stored as ``rollout.obs["oracle"]``
        (the value, entropy and AFSO terms stay): behaviour cloning / DAgger on the same data
        path, so a warm start and the PPO that follows it share one update.

        ``replay``: one more imitation pass over an earlier rollout (DAgger's aggregated data):
        one epoch, no value loss (its returns are of an older policy), the schedule and the
        update count untouched."""
        cfg = self.config
        imitate = imitate or replay
        epochs, value_coef = (1, 0.0) if replay else (cfg.epochs, cfg.value_coef)
        lr, clip = self.schedule(self.update_count)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        adv, returns = gae(rollout.rewards, rollout.values, rollout.dones, cfg.gamma, cfg.gae_lambda)
        dev = self.device
        adv_t = torch.from_numpy(adv).to(dev)
        if cfg.normalize_advantages:
            mean, std = _global_mean_std(adv_t)
            adv_t = (adv_t - mean) / (std + 1e-5)
        T, E = rollout.T, rollout.E
        obs = {k: torch.from_numpy(v[:T]).to(dev) for k, v in rollout.obs.items() if k not in TRAINING_KEYS}
        teacher = torch.from_numpy(rollout.obs["oracle"][:T]).to(dev) if imitate else None
        label_weights = None
        if imitate and self.arrival_weight != 1.0:
            if "arrival" not in rollout.obs:
                raise ValueError("imitation.arrival_weight needs the rollout's arrival flags (obs 'arrival')")
            arrival = torch.from_numpy(rollout.obs["arrival"][:T]).to(dev)
            label_weights = torch.where(arrival.bool(), self.arrival_weight, 1.0).float()
        goal_target = None
        if cfg.goal_coef > 0:
            if "goal" not in rollout.obs:
                raise ValueError("ppo.goal_coef > 0 needs the goal head's targets (obs 'goal'): set model.goal_head")
            goal_target = torch.from_numpy(rollout.obs["goal"][:T]).to(dev)
        alt_all = rollout.obs.get("alt_spectrogram")
        alt_all = torch.from_numpy(alt_all[:T]).to(dev) if alt_all is not None else None
        actions = torch.from_numpy(rollout.actions).to(dev)
        old_log_probs = torch.from_numpy(rollout.log_probs).to(dev)
        old_values = torch.from_numpy(rollout.values[:T]).to(dev)
        returns_t = torch.from_numpy(returns).to(dev)
        masks = torch.from_numpy(rollout.masks[:T]).to(dev)
        state0 = rollout.state0.to(dev)
        stats = {
            "policy_loss": 0.0,
            "value_loss": 0.0,
            "entropy": 0.0,
            "afso_loss": 0.0,
            "approx_kl": 0.0,
            "clip_fraction": 0.0,
            "stop_prob": 0.0,
            "imitation_accuracy": 0.0,
            "goal_loss": 0.0,
            "goal_bearing_error": 0.0,
        }
        per_mb = E // cfg.minibatches
        n = 0
        for _ in range(epochs):
            order = torch.randperm(E, generator=self.generator) if cfg.minibatches > 1 else torch.arange(E)
            for m in range(cfg.minibatches):
                envs = order[m * per_mb : (m + 1) * per_mb]
                mb_obs = {k: v[:, envs] for k, v in obs.items()}
                afso_index = alt = None
                if self.afso is not None and alt_all is not None:
                    afso_index = sample_indices(
                        T * len(envs), self.afso.batch, self.afso.batch_sampling, self.generator
                    )
                    alt = alt_all[:, envs].reshape(T * len(envs), *alt_all.shape[2:])[afso_index]
                logits, values, z, z_alt, goal = self.forward(
                    mb_obs, state0[:, envs], masks[:, envs], afso_index, alt, goal_target is not None
                )
                dist_ = Categorical(logits=logits)
                new_log_probs = dist_.log_prob(actions[:, envs])
                entropy = dist_.entropy().mean()
                policy_loss, value_loss = ppo_losses(
                    new_log_probs,
                    old_log_probs[:, envs],
                    adv_t[:, envs],
                    values,
                    old_values[:, envs],
                    returns_t[:, envs],
                    clip,
                    cfg.clipped_value_loss,
                )
                if teacher is not None:
                    weights = label_weights[:, envs] if label_weights is not None else None
                    policy_loss, accuracy = imitation_loss(logits, teacher[:, envs], weights)
                    stats["imitation_accuracy"] += float(accuracy)
                loss = policy_loss + value_coef * value_loss - cfg.entropy_coef * entropy
                afso_loss = torch.zeros(())
                if z is not None:
                    afso_loss = info_nce(z, z_alt, self.afso.temperature)
                    loss = loss + self.afso.weight * afso_loss
                if goal is not None:
                    goal_loss, bearing_error = goal_head_loss(goal, goal_target[:, envs])
                    loss = loss + cfg.goal_coef * goal_loss
                    stats["goal_loss"] += float(goal_loss.detach())
                    stats["goal_bearing_error"] += float(bearing_error)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                with torch.no_grad():
                    log_ratio = new_log_probs - old_log_probs[:, envs]
                    stats["approx_kl"] += float(((log_ratio.exp() - 1) - log_ratio).mean())
                    stats["clip_fraction"] += float(((log_ratio.exp() - 1).abs() > clip).float().mean())
                    # A policy whose STOP has died (~2e-4 everywhere) can never meet the success reward:
                    # the collapse is visible here long before SR says anything.
                    stats["stop_prob"] += float(dist_.probs[..., self.policy.stop_action].mean())
                stats["policy_loss"] += float(policy_loss.detach())
                stats["value_loss"] += float(value_loss.detach())
                stats["entropy"] += float(entropy.detach())
                stats["afso_loss"] += float(afso_loss.detach())
                n += 1
        if not replay:
            self.update_count += 1
        out = {k: v / n for k, v in stats.items()}
        out.update(lr=lr, clip=clip, explained_variance=explained_variance(rollout.values[:T], returns))
        return out
