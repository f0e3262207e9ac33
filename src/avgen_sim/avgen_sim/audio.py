"""What the agent hears each step: the looped source sound through the BRIR of its pose.

Two renderings of step k (``T`` samples, 1 s by default):

- ``steady`` (default): the source has been looping for a long time, so the segment contains the
  reverberation of earlier seconds; there is no silent onset and the distance of the source is
  not given away by the arrival delay of the first sound (thesis 5.4).
- ``soundspaces``: SoundSpaces' rendering, the first T samples of the full convolution of the
  source's k-th second with the RIR, silence included.

:class:`AudioRenderer` plugs this into the environments (the ``audio`` observation), with caches
for BRIRs, audio and features per (scene, source, pose, sound): training revisits poses a lot.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal

from avgen_sim.acoustics import BRIR, AcousticConfig, BRIRModel
from avgen_sim.features import intensity, spectrogram
from avgen_sim.sounds import SoundBank
from avgen_sim.world import SceneEntry

ONSET_MODES = ("steady", "soundspaces")


def render_steady(clip: np.ndarray, rir: np.ndarray, step: int, samples: int) -> np.ndarray:
    """Step ``step`` of the looped ``clip`` (P,) heard through ``rir`` (2, L) -> (2, samples)."""
    clip = np.asarray(clip, dtype=np.float64)
    period = len(clip)
    if period == samples:
        # Periodic input: the steady-state output is the circular convolution with the RIR
        # folded onto one period.
        folded = np.zeros((rir.shape[0], samples))
        for k in range(0, rir.shape[1], samples):
            seg = rir[:, k : k + samples]
            folded[:, : seg.shape[1]] += seg
        out = np.fft.irfft(np.fft.rfft(clip)[None, :] * np.fft.rfft(folded, axis=1), n=samples, axis=1)
        return out.astype(np.float32)
    start = step * samples - (rir.shape[1] - 1)
    idx = np.mod(np.arange(start, (step + 1) * samples), period)
    return signal.fftconvolve(clip[idx][None, :], rir, mode="valid", axes=1)[:, :samples].astype(np.float32)


def render_onset(clip: np.ndarray, rir: np.ndarray, step: int, samples: int) -> np.ndarray:
    """SoundSpaces: the first ``samples`` of conv(second ``step`` of the clip, rir)."""
    clip = np.asarray(clip, dtype=np.float64)
    idx = np.mod(np.arange(step * samples, (step + 1) * samples), len(clip))
    return signal.fftconvolve(clip[idx][None, :], rir, mode="full", axes=1)[:, :samples].astype(np.float32)


def render(clip: np.ndarray, rir: np.ndarray, step: int, samples: int, onset_mode: str = "steady") -> np.ndarray:
    if onset_mode == "steady":
        return render_steady(clip, rir, step, samples)
    if onset_mode == "soundspaces":
        return render_onset(clip, rir, step, samples)
    raise ValueError(f"onset_mode must be one of {ONSET_MODES}, not {onset_mode!r}")


@dataclass
class _Episode:
    entry: SceneEntry
    source: np.ndarray  # (2,) goal position
    clip: np.ndarray
    clip_key: str


class AudioRenderer:
    """Audio provider of the environments: ``begin_episode`` sets the source and sound of an env,
    ``render`` returns (E, 2, samples) audio for listeners at given poses."""

    def __init__(
        self,
        bank: SoundBank | None = None,
        config: AcousticConfig | None = None,
        onset_mode: str = "steady",
        seconds_per_step: float = 1.0,
        brir_cache: int = 4096,
        audio_cache: int = 4096,
    ) -> None:
        if onset_mode not in ONSET_MODES:
            raise ValueError(f"onset_mode must be one of {ONSET_MODES}, not {onset_mode!r}")
        self.config = config or AcousticConfig()
        self.bank = bank or SoundBank(self.config.sample_rate)
        if self.bank.sample_rate != self.config.sample_rate:
            raise ValueError("the sound bank and the acoustics must use the same sample rate")
        self.onset_mode = onset_mode
        self.sample_rate = self.config.sample_rate
        self.samples_per_step = int(round(seconds_per_step * self.sample_rate))
        self._models: dict[str, BRIRModel] = {}
        self._brir_cache = brir_cache
        self._episodes: dict[int, _Episode] = {}
        self._audio: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self._features: OrderedDict[tuple, tuple[np.ndarray, float]] = OrderedDict()
        self._audio_cache = audio_cache

    def model(self, entry: SceneEntry) -> BRIRModel:
        sid = entry.scene.scene_id
        if sid not in self._models:
            self._models[sid] = BRIRModel(entry.scene, self.config, cache_size=self._brir_cache)
        return self._models[sid]

    def brir(self, entry: SceneEntry, source_xy, listener_xy, yaw: float) -> BRIR:
        return self.model(entry).brir(source_xy, listener_xy, yaw)

    def begin_episode(
        self, env_index: int, resolved, clip: np.ndarray | None = None, clip_key: str | None = None
    ) -> None:
        """Start env ``env_index``'s episode: source at the goal, the episode's sound (or ``clip``)."""
        ep = resolved.episode
        if clip is None:
            clip, clip_key = self.bank.clip(ep.sound_id), ep.sound_id
        self._episodes[env_index] = _Episode(
            resolved.entry,
            np.asarray(ep.goal, dtype=np.float64),
            np.asarray(clip, dtype=np.float32),
            clip_key or f"clip:{id(clip)}",
        )

    def set_clip(self, env_index: int, clip: np.ndarray, clip_key: str) -> None:
        """Replace the source sound of a running episode (sound augmentation)."""
        self._episodes[env_index].clip = np.asarray(clip, dtype=np.float32)
        self._episodes[env_index].clip_key = clip_key

    def _key(self, env_index: int, listener_xy, yaw: float, step: int) -> tuple:
        ep = self._episodes[env_index]
        steady_same = self.onset_mode == "steady" and len(ep.clip) == self.samples_per_step
        k = 0 if steady_same else int(step) % max(1, int(np.ceil(len(ep.clip) / self.samples_per_step)))
        return (
            ep.entry.scene.scene_id,
            float(ep.source[0]),
            float(ep.source[1]),
            float(listener_xy[0]),
            float(listener_xy[1]),
            float(yaw),
            ep.clip_key,
            k,
        )

    def heard(self, env_index: int, listener_xy, yaw: float, step: int) -> np.ndarray:
        """(2, samples) audio of env ``env_index`` at a pose; cached (steady mode is step-free for
        one-period clips)."""
        ep = self._episodes[env_index]
        key = self._key(env_index, listener_xy, yaw, step)
        k = key[-1]
        cached = self._audio.get(key)
        if cached is not None:
            self._audio.move_to_end(key)
            return cached
        rir = self.brir(ep.entry, ep.source, listener_xy, yaw).data
        audio = render(ep.clip, rir, k, self.samples_per_step, self.onset_mode)
        self._audio[key] = audio
        if len(self._audio) > self._audio_cache:
            self._audio.popitem(last=False)
        return audio

    def render(
        self,
        env_indices: np.ndarray,
        entries: Sequence[SceneEntry],
        listener_xy: np.ndarray,
        listener_yaw: np.ndarray,
        step: np.ndarray,
    ) -> np.ndarray:
        out = np.empty((len(env_indices), 2, self.samples_per_step), dtype=np.float32)
        for i, env in enumerate(np.asarray(env_indices).tolist()):
            out[i] = self.heard(env, listener_xy[i], float(listener_yaw[i]), int(step[i]))
        return out

    def render_features(
        self,
        env_indices: np.ndarray,
        entries: Sequence[SceneEntry],
        listener_xy: np.ndarray,
        listener_yaw: np.ndarray,
        step: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Spectrograms (E, F, T, 2) and intensities (E,) of what the envs hear; cached."""
        specs, values = [], []
        for i, env in enumerate(np.asarray(env_indices).tolist()):
            key = self._key(env, listener_xy[i], float(listener_yaw[i]), int(step[i]))
            cached = self._features.get(key)
            if cached is None:
                audio = self.heard(env, listener_xy[i], float(listener_yaw[i]), int(step[i]))
                cached = (spectrogram(audio), float(intensity(audio)))
                self._features[key] = cached
                if len(self._features) > 4 * self._audio_cache:
                    self._features.popitem(last=False)
            else:
                self._features.move_to_end(key)
            specs.append(cached[0])
            values.append(cached[1])
        return np.stack(specs), np.asarray(values, dtype=np.float32)
