"""The three agents on one code base (ss_baselines' layer sizes, DESIGN.md section 4).

- AV-NAV: depth CNN + audio CNN -> GRU -> 4 low-level actions.
- AV-WaN: audio CNN + geometric-map CNN + acoustic-map CNN -> GRU -> 81 waypoints, masked by
  navigability (the centre, index 40, is STOP).
- AV-GeN: AV-WaN + the AFSO projection head on the audio features (used by the loss only).

Every policy maps a dict of observation tensors, a GRU state and episode masks to action logits,
a value and the new state; ``forward_sequence`` runs a whole rollout (T, B) with the state reset
wherever an episode began (masks 0), which is what PPO's recurrent update needs.
"""

from __future__ import annotations

import itertools

import torch
from torch import nn

from avgen_policy.afso import ProjectionHead
from avgen_policy.config import ModelConfig

NUM_WAYPOINTS = 81
STOP_INDEX = 40
NUM_ACTIONS = 4
MASKED = -1e9
GOAL_DIMS = 3  # cos bearing, sin bearing, log(1 + distance [m])
# Observation keys that only training has (AFSO's alternative audio, the oracle's labels, the goal
# head's target): never a policy input.
TRAINING_KEYS = ("alt_spectrogram", "oracle", "arrival", "goal")


def _conv_out(size: int, kernel: int, stride: int) -> int:
    return (size - kernel) // stride + 1


class ConvEncoder(nn.Module):
    """Conv stack -> flatten -> Linear -> ReLU (the ss_baselines encoder shape)."""

    def __init__(self, in_channels: int, shape: tuple[int, int], layers: list[tuple[int, int, int]], out: int) -> None:
        super().__init__()
        mods: list[nn.Module] = []
        h, w = shape
        c = in_channels
        for channels, kernel, stride in layers:
            mods += [nn.Conv2d(c, channels, kernel, stride), nn.ReLU()]
            h, w, c = _conv_out(h, kernel, stride), _conv_out(w, kernel, stride), channels
            if h < 1 or w < 1:
                raise ValueError(f"input {shape} is too small for the encoder layers {layers}")
        self.cnn = nn.Sequential(*mods, nn.Flatten())
        self.fc = nn.Sequential(nn.Linear(c * h * w, out), nn.ReLU())
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.cnn(x))


def audio_encoder(cfg: ModelConfig, in_channels: int = 2) -> ConvEncoder:
    c1, c2, c3 = cfg.audio_channels
    return ConvEncoder(in_channels, cfg.spectrogram_shape, [(c1, 5, 2), (c2, 3, 2), (c3, 3, 1)], cfg.hidden)


def prepare_depth(depth: torch.Tensor, max_depth: float) -> torch.Tensor:
    """(B, H, W, 1) REP-118 metres -> (B, 1, H, W) in [0, 1]: beyond range and NaN read as far,
    closer than the minimum as 0."""
    d = depth.permute(0, 3, 1, 2)
    d = torch.where(torch.isnan(d), torch.full_like(d, max_depth), d)
    return d.clamp(0.0, max_depth) / max_depth


# model.spectrogram_log: log(|STFT| + LOG_FLOOR), centred and scaled by the mean and standard
# deviation of 1,500 rendered train observations (``localisation.render_samples("train", "train",
# 1500, seed=5)``: -4.81 and 3.26).
LOG_FLOOR = 1e-4  # about the quietest quarter of the pooled bins sit below it
LOG_CENTRE, LOG_SPREAD = -4.8, 3.3


def prepare_spectrogram(spec: torch.Tensor, cfg: ModelConfig) -> torch.Tensor:
    """(B, F, T, 2) features (log1p of the pooled |STFT|) -> (B, 2, F, T) network input at about
    unit scale: ``spectrogram_scale`` times the features, or, with ``spectrogram_log``, the log
    magnitudes, whose left-right difference is the interaural level difference at any loudness."""
    x = spec.permute(0, 3, 1, 2)
    if cfg.spectrogram_log:
        return (torch.log(torch.expm1(x).clamp_min(0.0) + LOG_FLOOR) - LOG_CENTRE) / LOG_SPREAD
    return x * cfg.spectrogram_scale


def prepare_acoustic(crop: torch.Tensor) -> torch.Tensor:
    """Intensities span orders of magnitude: log1p(1000 x), a fixed, documented scale."""
    return torch.log1p(1000.0 * crop.clamp_min(0.0))


class RecurrentPolicy(nn.Module):
    """Shared GRU + actor-critic heads; subclasses define the encoders."""

    num_actions: int
    stop_action: int
    kind: str

    def __init__(self, cfg: ModelConfig, in_features: int) -> None:
        super().__init__()
        self.config = cfg
        self.gru = nn.GRU(in_features, cfg.hidden)
        for name, p in self.gru.named_parameters():
            if "weight" in name:
                nn.init.orthogonal_(p)
            else:
                nn.init.zeros_(p)
        self.actor = nn.Linear(cfg.hidden, self.num_actions)
        self.critic = nn.Linear(cfg.hidden, 1)
        nn.init.orthogonal_(self.actor.weight, gain=0.01)
        nn.init.zeros_(self.actor.bias)
        with torch.no_grad():  # STOP ends the episode: start with it unlikely (learned from there on)
            self.actor.bias[self.stop_action] = cfg.stop_bias
        nn.init.orthogonal_(self.critic.weight)
        nn.init.zeros_(self.critic.bias)
        self.goal = nn.Linear(cfg.hidden, GOAL_DIMS) if cfg.goal_head else None

    def initial_state(self, batch: int) -> torch.Tensor:
        return torch.zeros(1, batch, self.config.hidden)

    def encode(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(features for the GRU, audio features)."""
        raise NotImplementedError

    def mask_logits(self, logits: torch.Tensor, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return logits

    def forward(self, obs: dict[str, torch.Tensor], state: torch.Tensor, masks: torch.Tensor):
        """One step for a batch: obs (B, ...), state (1, B, H), masks (B,) 0 at episode starts."""
        x, audio = self.encode(obs)
        out, state = self.gru(x.unsqueeze(0), state * masks.view(1, -1, 1))
        h = out.squeeze(0)
        return self.mask_logits(self.actor(h), obs), self.critic(h).squeeze(-1), state, audio

    def forward_sequence(
        self, obs: dict[str, torch.Tensor], state: torch.Tensor, masks: torch.Tensor, with_goal: bool = False
    ):
        """A rollout: obs (T, B, ...), initial state (1, B, H), masks (T, B). Returns logits,
        values, audio features, and with ``with_goal`` the goal head's predictions (T, B, 3)."""
        t, b = masks.shape
        flat = {k: v.reshape(t * b, *v.shape[2:]) for k, v in obs.items()}
        x, audio = self.encode(flat)
        x = x.view(t, b, -1)
        # The state is cut wherever an episode starts: one GRU call per stretch of steps in which
        # no env of the batch starts one (the step-by-step loop in a few calls instead of t; the
        # PPO update of the av_wan cpu preset went from 0.83 to 0.69 s, the parameters within 6e-8).
        starts = torch.nonzero((masks[1:] == 0).any(dim=1)).flatten() + 1
        bounds = [0, *starts.tolist(), t]
        outs = []
        for i0, i1 in itertools.pairwise(bounds):
            out, state = self.gru(x[i0:i1], state * masks[i0].view(1, -1, 1))
            outs.append(out)
        h = torch.cat(outs, dim=0).view(t * b, -1)
        logits = self.mask_logits(self.actor(h), flat)
        out = (logits.view(t, b, -1), self.critic(h).view(t, b), audio.view(t, b, -1))
        if with_goal:
            if self.goal is None:
                raise ValueError("this policy has no goal head (model.goal_head is false)")
            return (*out, self.goal(h).view(t, b, GOAL_DIMS))
        return out


class AVNav(RecurrentPolicy):
    num_actions = NUM_ACTIONS
    stop_action = 0
    kind = "av_nav"

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__(cfg, 2 * cfg.hidden)
        self.audio = audio_encoder(cfg)
        self.depth = ConvEncoder(1, cfg.depth_shape, [(32, 8, 4), (64, 4, 2), (64, 3, 2)], cfg.hidden)

    def encode(self, obs):
        audio = self.audio(prepare_spectrogram(obs["spectrogram"], self.config))
        depth = self.depth(prepare_depth(obs["depth"], self.config.depth_max))
        return torch.cat([audio, depth], dim=1), audio


class AVWaN(RecurrentPolicy):
    num_actions = NUM_WAYPOINTS
    stop_action = STOP_INDEX
    kind = "av_wan"

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__(cfg, 3 * cfg.hidden)
        self.audio = audio_encoder(cfg)
        self.map = ConvEncoder(2, (cfg.map_size, cfg.map_size), [(32, 8, 4), (64, 4, 2), (32, 3, 1)], cfg.hidden)
        self.acoustic = ConvEncoder(
            1, (cfg.acoustic_crop, cfg.acoustic_crop), [(32, 5, 2), (64, 3, 1), (32, 3, 1)], cfg.hidden
        )

    def encode(self, obs):
        audio = self.audio(prepare_spectrogram(obs["spectrogram"], self.config))
        geo = self.map(obs["occupancy"])
        acoustic = self.acoustic(prepare_acoustic(obs["acoustic"]).unsqueeze(1))
        return torch.cat([audio, geo, acoustic], dim=1), audio

    def mask_logits(self, logits, obs):
        return logits.masked_fill(~obs["navigable"], MASKED)


class AVGeN(AVWaN):
    kind = "av_gen"

    def __init__(
        self, cfg: ModelConfig, head_hidden: int = 256, head_out: int = 128, projection_head: bool = True
    ) -> None:
        super().__init__(cfg)
        self.head = ProjectionHead(cfg.hidden, head_hidden, head_out) if projection_head else nn.Identity()

    def project(self, audio_features: torch.Tensor) -> torch.Tensor:
        return self.head(audio_features)


POLICIES = {"av_nav": AVNav, "av_wan": AVWaN, "av_gen": AVGeN}
