"""AFSO: Audio Feature Similarity Optimisation (thesis 3.4), the InfoNCE loss on audio features.

For N steps of a rollout the audio encoder sees the heard spectrogram and an *alternative* one:
the same binaural RIR (same place, same goal) with another training sound. Their features,
through the projection head, are positives; every other feature of the 2N is a negative
(NT-Xent: the 2N x 2N cosine-similarity matrix over temperature tau, the diagonal excluded,
cross-entropy towards the paired index). So the encoder learns what the two sounds share - where
the sound comes from - and not what the sound is.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812 - the PyTorch convention
from torch import nn


def info_nce(features: torch.Tensor, alternatives: torch.Tensor, temperature: float = 0.07) -> torch.Tensor:
    """NT-Xent between paired rows of ``features`` and ``alternatives`` (both (N, D))."""
    if features.shape != alternatives.shape:
        raise ValueError(f"feature shapes differ: {tuple(features.shape)} vs {tuple(alternatives.shape)}")
    n = features.shape[0]
    z = F.normalize(torch.cat([features, alternatives], dim=0), dim=1)
    logits = z @ z.T / temperature
    logits = logits.masked_fill(torch.eye(2 * n, dtype=torch.bool, device=z.device), float("-inf"))
    targets = torch.cat([torch.arange(n, 2 * n), torch.arange(0, n)]).to(z.device)
    return F.cross_entropy(logits, targets)


class ProjectionHead(nn.Module):
    """g: 2-layer MLP (ReLU) on the audio encoder's features."""

    def __init__(self, in_features: int, hidden: int = 256, out: int = 128) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(in_features, hidden), nn.ReLU(), nn.Linear(hidden, out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def sample_indices(total: int, n: int, batch_sampling: bool, generator: torch.Generator) -> torch.Tensor:
    """Which rollout samples AFSO pairs: N drawn at random from the batch (batch sampling, which
    removes most false negatives - revisits of the same place - and near-duplicates of
    consecutive steps), or every sample of the batch."""
    if not batch_sampling:
        return torch.arange(total)
    return torch.randperm(total, generator=generator)[: min(n, total)]
