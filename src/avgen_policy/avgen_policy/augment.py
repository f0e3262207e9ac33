"""Source-sound augmentation (thesis 3.5): new sources made from the training sounds only.

Per episode the goal's sound is a mix-up of two training sounds, each reversed with
probability ``p``, mixed with ``lambda ~ Beta(alpha, alpha)`` and loudness-normalised again;
per step the *alternative* sound for AFSO is drawn by the same pipeline. ``mixup`` / ``reverse``
switch the two halves (both off: the plain training sound, as AV-WaN).

``generated`` (a cpu-recipe departure, not the thesis') replaces each ingredient, with that
probability, by a fresh :func:`avgen_sim.sounds.random_source`: a sound of no family, so that
73 training sounds are not all the network ever hears.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from avgen_sim.sounds import GENERATED_PREFIX, SoundBank, normalise, random_source


@dataclass(frozen=True)
class AugmentConfig:
    # Off unless a config turns them on (av_gen.yaml does): an agent whose config names only some
    # keys of this section (``--set augment.generated=0.5`` on av_wan) gets no mix-up or reversal.
    mixup: bool = False
    reverse: bool = False
    alpha: float = 1.0  # Beta(alpha, alpha) mix-up weight
    reverse_prob: float = 0.5
    generated: float = 0.0  # share of source ingredients drawn as fresh generated sounds

    @property
    def active(self) -> bool:
        return self.mixup or self.reverse or self.generated > 0

    def __post_init__(self) -> None:
        if not self.alpha > 0:
            raise ValueError(f"alpha must be positive, got {self.alpha}")
        if not 0.0 <= self.reverse_prob <= 1.0:
            raise ValueError(f"reverse_prob must be in [0, 1], got {self.reverse_prob}")
        if not 0.0 <= self.generated <= 1.0:
            raise ValueError(f"generated must be in [0, 1], got {self.generated}")


@dataclass(frozen=True)
class AugmentedSound:
    clip: np.ndarray
    key: str  # identifies the clip (caches, logs): ids, reversals, lambda
    parts: tuple[str, ...]  # the sound ids it is made of


class SoundAugmenter:
    """Draws augmented sounds from ``pool`` (training sound ids) only."""

    def __init__(self, bank: SoundBank, pool: Sequence[str], config: AugmentConfig, seed: int = 0) -> None:
        if len(pool) < 2 and config.mixup:
            raise ValueError("mix-up needs at least two training sounds")
        self.bank, self.pool, self.config = bank, list(pool), config
        self.rng = np.random.default_rng(seed)

    def _generated(self) -> tuple[np.ndarray, str, str]:
        seed = int(self.rng.integers(2**63))  # the key names the clip: equal keys, equal clips
        key = f"{GENERATED_PREFIX}{seed}"
        return random_source(np.random.default_rng(seed), self.bank.sample_rate), key, key

    def _one(self) -> tuple[np.ndarray, str, str]:
        if self.config.generated and self.rng.random() < self.config.generated:
            return self._generated()
        sid = str(self.pool[int(self.rng.integers(len(self.pool)))])
        clip = self.bank.clip(sid)
        if self.config.reverse and self.rng.random() < self.config.reverse_prob:
            return clip[::-1].copy(), f"{sid}~r", sid
        return clip, sid, sid

    def draw(self, base: str | None = None) -> AugmentedSound:
        """A new source sound; ``base`` (the episode's sampled sound) is the first ingredient
        when given, so episodes keep their sampled sound's identity in logs."""
        cfg = self.config
        if base is not None and cfg.generated and self.rng.random() < cfg.generated:
            clip_a, key_a, id_a = self._generated()
        elif base is not None:
            clip_a = self.bank.clip(base)
            key_a, id_a = base, base
            if cfg.reverse and self.rng.random() < cfg.reverse_prob:
                clip_a, key_a = clip_a[::-1].copy(), f"{base}~r"
        else:
            clip_a, key_a, id_a = self._one()
        if not cfg.mixup:
            return AugmentedSound(clip_a, key_a, (id_a,))
        clip_b, key_b, id_b = self._one()
        lam = float(self.rng.beta(cfg.alpha, cfg.alpha))
        n = min(len(clip_a), len(clip_b))
        mixed = lam * clip_a[:n].astype(np.float64) + (1 - lam) * clip_b[:n].astype(np.float64)
        try:
            clip = normalise(mixed)
        except Exception:  # two sounds that cancel exactly: keep the first
            clip = clip_a
        # lambda in full (repr round-trips): the audio caches take equal keys for equal clips
        return AugmentedSound(clip, f"mix({key_a},{key_b},{lam!r})", (id_a, id_b))
