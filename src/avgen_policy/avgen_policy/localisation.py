"""How much one step of binaural audio tells about where the sound comes from.

A probe, not part of any agent: at random (source, listener pose) pairs of a split's homes it
renders what the agent hears (the same spectrogram as its observation), trains the agents' own
audio encoder to predict the egocentric bearing of the first arrival (the source in line of sight,
else the portal the sound bends through last), and reports the bearing errors on held-out homes
and sounds, in and out of line of sight, beside a shuffled-prediction chance level. It also
measures the direct-to-rest energy ratio of each BRIR (the first arrival's 5 ms window against
everything else), the physical reason a direction is hard to hear out of sight.

Used to decide whether a measured HRTF (a SOFA file such as Debian libmysofa's MIT KEMAR) helps
the agents: same poses, same sounds, two heads; and whether the interaural phase, which the
magnitude spectrogram drops, would (``FEATURES``: the same encoder on the magnitudes, on the
interaural coherence of :func:`avgen_sim.features.interaural_coherence`, or on both); and which
input scale of the magnitudes serves it better (``log_magnitude``: ``model.spectrogram_log``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from avgen_policy.config import ModelConfig
from avgen_policy.networks import audio_encoder, prepare_spectrogram
from avgen_sim import sounds
from avgen_sim.acoustics import AcousticConfig
from avgen_sim.audio import AudioRenderer
from avgen_sim.episodes import Episode, ResolvedEpisode, scene_ids
from avgen_sim.features import interaural_coherence, spectrogram
from avgen_sim.world import SceneLibrary

FEATURES = ("magnitude", "log_magnitude", "phase", "magnitude+phase")


@dataclass
class Samples:
    features: np.ndarray  # (N, 65, 26, 2) the agent's audio observation
    bearing: np.ndarray  # (N,) egocentric bearing of the first arrival [rad], REP-103 (left positive)
    line_of_sight: np.ndarray  # (N,) bool
    drr_db: np.ndarray  # (N,) direct-to-rest energy ratio of the BRIR [dB]
    phase: np.ndarray | None = None  # (N, 65, 26, 2) interaural coherence (real, imaginary)

    def inputs(self, features: str = "magnitude") -> torch.Tensor:
        """(N, C, F, T) encoder input: the agent's magnitudes (as the default input or as the log
        magnitudes of ``model.spectrogram_log``), the interaural coherence, or magnitudes and phase."""
        if features not in FEATURES:
            raise ValueError(f"features must be one of {FEATURES}, not {features!r}")
        # the magnitudes as the agents' encoder gets them (model.spectrogram_log off or on)
        cfg = ModelConfig(spectrogram_log=features == "log_magnitude")
        parts = [prepare_spectrogram(torch.as_tensor(self.features), cfg)] if features != "phase" else []
        if features in ("phase", "magnitude+phase"):
            if self.phase is None:
                raise ValueError("these samples were rendered without the interaural coherence")
            parts.append(torch.as_tensor(self.phase).permute(0, 3, 1, 2))
        return torch.cat(parts, dim=1)


def render_samples(
    scene_split: str,
    sound_split: str,
    count: int,
    seed: int,
    sofa_path: str | None = None,
    listeners_per_source: int = 8,
    progress=None,
) -> Samples:
    """``count`` observations at random grid poses (yaw a multiple of 90 degrees) of the split's
    homes, each source heard from ``listeners_per_source`` poses."""
    rng = np.random.default_rng(seed)
    library = SceneLibrary()
    audio = AudioRenderer(config=AcousticConfig(sofa_path=sofa_path), brir_cache=64, audio_cache=64)
    homes, sound_ids = scene_ids(scene_split), sounds.split_ids(sound_split)
    feats, phases, bearings, los, drr = [], [], [], [], []
    while len(feats) < count:
        entry = library.get(homes[int(rng.integers(len(homes)))])
        graph = entry.graph
        goal = int(rng.integers(graph.num_nodes))
        source = graph.positions[goal]
        episode = Episode("probe", entry.scene.scene_id, tuple(source), 0, tuple(source),
                          sound_ids[int(rng.integers(len(sound_ids)))], 0.0, 0.0, 0, True)  # fmt: skip
        audio.begin_episode(0, ResolvedEpisode(episode, entry, goal, goal))
        model = audio.model(entry)
        others = np.flatnonzero(np.arange(graph.num_nodes) != goal)
        for node in rng.choice(others, size=min(listeners_per_source, len(others)), replace=False):
            if len(feats) == count:
                break
            listener = graph.positions[node]
            yaw = float(rng.integers(4)) * np.pi / 2
            arrivals = model.arrivals(source, listener)
            brir = audio.brir(entry, source, listener, yaw)
            target = arrivals.portal if arrivals.portal is not None else source
            v = np.asarray(target, dtype=np.float64) - listener
            heard = audio.heard(0, listener, yaw, 0)
            feats.append(spectrogram(heard))
            phases.append(interaural_coherence(heard))
            bearings.append(float(np.angle(np.exp(1j * (np.arctan2(v[1], v[0]) - yaw)))))
            los.append(arrivals.portal is None)
            drr.append(brir.direct_to_reverberant_db())
            if progress is not None:
                progress.update(1)
    return Samples(np.stack(feats), np.array(bearings), np.array(los), np.array(drr), np.stack(phases))


def train_bearing(train: Samples, epochs: int, seed: int, hidden: int = 128, features: str = "magnitude") -> nn.Module:
    """The agents' audio encoder (cpu preset width) + a linear (cos, sin) head, fitted by MSE."""
    torch.manual_seed(seed)
    x = train.inputs(features)
    encoder = audio_encoder(ModelConfig(hidden=hidden), in_channels=x.shape[1])
    net = nn.Sequential(encoder, nn.Linear(hidden, 2))
    y = torch.as_tensor(np.stack([np.cos(train.bearing), np.sin(train.bearing)], 1), dtype=torch.float32)
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=gen)
        for i in range(0, len(x), 128):
            batch = order[i : i + 128]
            loss = ((net(x[batch]) - y[batch]) ** 2).sum(1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return net.eval()


def bearing_errors(predicted: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute errors [deg], and the same forgiving a front/back mirror (bearing -> pi - bearing),
    the confusion a head without pinnae cannot resolve."""
    err = np.degrees(np.abs(np.angle(np.exp(1j * (predicted - true)))))
    mirrored = np.degrees(np.abs(np.angle(np.exp(1j * (np.pi - predicted - true)))))
    return err, np.minimum(err, mirrored)


def summarise(predicted: np.ndarray, val: Samples, seed: int) -> dict:
    err, fb = bearing_errors(predicted, val.bearing)
    chance, chance_fb = bearing_errors(np.random.default_rng(seed).permutation(predicted), val.bearing)
    out = {
        "median_error_deg": float(np.median(err)),
        "within_45_deg": float((err < 45).mean()),
        "within_45_deg_front_back_forgiven": float((fb < 45).mean()),
        "chance_median_error_deg": float(np.median(chance)),
        "chance_within_45_deg": float((chance < 45).mean()),
        "chance_within_45_deg_front_back_forgiven": float((chance_fb < 45).mean()),
        "line_of_sight_share": float(val.line_of_sight.mean()),
    }
    for name, mask in (("line_of_sight", val.line_of_sight), ("out_of_sight", ~val.line_of_sight)):
        if mask.any():
            out[f"{name}_median_error_deg"] = float(np.median(err[mask]))
            out[f"{name}_within_45_deg"] = float((err[mask] < 45).mean())
            out[f"{name}_drr_db_median"] = float(np.median(val.drr_db[mask]))
    return out


def predict(net: nn.Module, samples: Samples, features: str = "magnitude") -> np.ndarray:
    with torch.no_grad():
        out = net(samples.inputs(features)).numpy()
    return np.arctan2(out[:, 1], out[:, 0])
