"""AFSO's InfoNCE against a direct NumPy computation; source-sound augmentation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from avgen_policy.afso import info_nce, sample_indices
from avgen_policy.augment import AugmentConfig, SoundAugmenter
from avgen_sim import sounds
from avgen_sim.sounds import SoundBank


def numpy_nt_xent(a: np.ndarray, b: np.ndarray, tau: float) -> float:
    z = np.concatenate([a, b])
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    n = len(a)
    total = 0.0
    for i in range(2 * n):
        j = (i + n) % (2 * n)  # the positive: the paired index in the other half
        sims = z @ z[i] / tau
        others = [k for k in range(2 * n) if k != i]  # the diagonal (self) is excluded
        total += -(sims[j] - np.log(np.sum(np.exp(sims[others]))))
    return total / (2 * n)


def test_info_nce_matches_numpy_with_paired_positives_and_no_diagonal():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((6, 5)), rng.standard_normal((6, 5))
    ours = float(info_nce(torch.from_numpy(a), torch.from_numpy(b), 0.07))
    assert ours == pytest.approx(numpy_nt_xent(a, b, 0.07), rel=1e-6)
    # Positives are the paired rows: pairing the right rows gives a low loss, shuffled ones a high loss.
    paired = float(info_nce(torch.from_numpy(a), torch.from_numpy(a + 1e-3 * b), 0.07))
    shuffled = float(info_nce(torch.from_numpy(a), torch.from_numpy(a[::-1].copy()), 0.07))
    assert paired < 0.05 < shuffled


def test_batch_sampling_draws_n_without_replacement_or_uses_all():
    g = torch.Generator().manual_seed(0)
    idx = sample_indices(100, 16, True, g)
    assert len(idx) == 16 and len(set(idx.tolist())) == 16 and int(idx.max()) < 100
    assert sample_indices(100, 16, False, g).tolist() == list(range(100))


@pytest.fixture(scope="module")
def bank():
    return SoundBank()


@pytest.mark.parametrize(("mixup", "reverse"), [(True, True), (True, False), (False, True)])
def test_augmented_sounds_never_draw_on_val_or_test_sounds(bank, mixup, reverse):
    train = set(sounds.split_ids("train"))
    aug = SoundAugmenter(bank, sorted(train), AugmentConfig(mixup=mixup, reverse=reverse), seed=1)
    keys = []
    for i in range(300):
        s = aug.draw(base=sorted(train)[i % len(train)] if i % 2 else None)
        assert set(s.parts) <= train
        assert len(s.parts) == (2 if mixup else 1)
        assert np.isfinite(s.clip).all() and len(s.clip) == 16000
        keys.append(s.key)
    reversed_share = np.mean(["~r" in k for k in keys])
    assert (reversed_share > 0.3) if reverse else reversed_share == 0.0
    if mixup:
        rms = [np.sqrt(np.mean(aug.draw().clip.astype(float) ** 2)) for _ in range(20)]
        assert np.all(np.array(rms) <= sounds.TARGET_RMS * 1.001)  # loudness-normalised again


def test_mixup_weight_follows_beta(bank):
    aug = SoundAugmenter(bank, sounds.split_ids("train"), AugmentConfig(mixup=True, reverse=False, alpha=1.0), seed=2)
    lams = [float(aug.draw().key.rsplit(",", 1)[1].rstrip(")")) for _ in range(400)]
    assert 0.45 < np.mean(lams) < 0.55 and np.std(lams) == pytest.approx(np.sqrt(1 / 12), abs=0.03)  # Beta(1,1)


def test_generated_sounds_replace_the_share_asked_and_reproduce_from_their_key(bank):
    train = sorted(sounds.split_ids("train"))
    aug = SoundAugmenter(bank, train, AugmentConfig(mixup=False, reverse=False, generated=0.5), seed=3)
    drawn = [aug.draw(base=train[i % len(train)]) for i in range(400)]
    generated = [s for s in drawn if s.key.startswith(sounds.GENERATED_PREFIX)]
    assert 0.4 < len(generated) / len(drawn) < 0.6
    assert all(s.parts == (s.key,) for s in generated)  # no bank sound in them
    assert {s.parts[0] for s in drawn if not s.key.startswith(sounds.GENERATED_PREFIX)} <= set(train)
    assert len({s.key for s in generated}) == len(generated)  # a fresh sound each time
    seed = int(generated[0].key.removeprefix(sounds.GENERATED_PREFIX))
    assert np.array_equal(generated[0].clip, sounds.random_source(np.random.default_rng(seed)))
    # AFSO's alternatives (no base) and mix-up partners draw generated sounds with the same share.
    aug = SoundAugmenter(bank, train, AugmentConfig(mixup=True, reverse=False, generated=1.0), seed=4)
    assert all(all(p.startswith(sounds.GENERATED_PREFIX) for p in aug.draw().parts) for _ in range(20))


@pytest.mark.parametrize("share", [-0.1, 1.5, float("nan")])
def test_generated_share_outside_0_1_is_refused(share):
    with pytest.raises(ValueError, match="generated must be in"):
        AugmentConfig(generated=share)
