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
import scipy.fft

from avgen_sim import kernels
from avgen_sim.acoustics import BRIR, AcousticConfig, BRIRModel
from avgen_sim.features import intensity, spectrogram
from avgen_sim.lazy import scipy_signal
from avgen_sim.sounds import SoundBank
from avgen_sim.world import SceneEntry

ONSET_MODES = ("steady", "soundspaces")


def folded_spectrum(rir: np.ndarray, samples: int) -> np.ndarray:
    """rfft of the RIR folded onto one period of ``samples``: with it, the steady state of a
    periodic source is one multiplication and one inverse FFT."""
    folded = np.zeros((rir.shape[0], samples))
    for k in range(0, rir.shape[1], samples):
        seg = rir[:, k : k + samples]
        folded[:, : seg.shape[1]] += seg
    return fft_module().rfft(folded, axis=1)


def fft_module():
    """The FFT of the steady-state render: NumPy's on the reference path; scipy.fft (the same
    pocketfft algorithm, 2-3 times faster on these 16,000-sample frames) with the compiled kernels."""
    return scipy.fft if kernels.compiled() else np.fft


def render_steady(
    clip: np.ndarray, rir: np.ndarray, step: int, samples: int, spectra: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """Step ``step`` of the looped ``clip`` (P,) heard through ``rir`` (2, L) -> (2, samples).
    ``spectra`` = (rfft of the clip, :func:`folded_spectrum` of the RIR), when already known."""
    clip = np.asarray(clip, dtype=np.float64)
    period = len(clip)
    if period == samples:
        # Periodic input: the steady-state output is the circular convolution with the RIR
        # folded onto one period.
        clip_f, rir_f = spectra if spectra is not None else (fft_module().rfft(clip), folded_spectrum(rir, samples))
        return fft_module().irfft(clip_f[None, :] * rir_f, n=samples, axis=1).astype(np.float32)
    start = step * samples - (rir.shape[1] - 1)
    idx = np.mod(np.arange(start, (step + 1) * samples), period)
    return scipy_signal().fftconvolve(clip[idx][None, :], rir, mode="valid", axes=1)[:, :samples].astype(np.float32)


def render_onset(clip: np.ndarray, rir: np.ndarray, step: int, samples: int) -> np.ndarray:
    """SoundSpaces: the first ``samples`` of conv(second ``step`` of the clip, rir)."""
    clip = np.asarray(clip, dtype=np.float64)
    idx = np.mod(np.arange(step * samples, (step + 1) * samples), len(clip))
    return scipy_signal().fftconvolve(clip[idx][None, :], rir, mode="full", axes=1)[:, :samples].astype(np.float32)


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
    clip_spectrum: np.ndarray | None = None


MODEL_CACHE = 96  # scenes whose acoustic model is kept (every training home of the thesis' 59 fits)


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
        # Acoustic models of the scenes heard last (a portal grid and source fields each, 2-6 MB):
        # bounded, since training on generated homes meets a new scene in almost every episode.
        self._models: OrderedDict[str, BRIRModel] = OrderedDict()
        # One LRU over all scenes (memory is bounded whatever the number of scenes): BRIR and its
        # folded spectrum, 128 KB + 128 KB each at 16 kHz.
        self._brirs: OrderedDict[tuple, tuple[BRIR, np.ndarray | None]] = OrderedDict()
        self._brir_cache = brir_cache
        self._episodes: dict[int, _Episode] = {}
        self._audio: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self._features: OrderedDict[tuple, tuple[np.ndarray, float]] = OrderedDict()
        self._intensities: OrderedDict[tuple, float] = OrderedDict()
        self._audio_cache = audio_cache

    def model(self, entry: SceneEntry) -> BRIRModel:
        sid = entry.scene.scene_id
        model = self._models.get(sid)
        if model is None:
            model = self._models[sid] = BRIRModel(entry.scene, self.config, cache_size=0)  # cached here, globally
            if len(self._models) > MODEL_CACHE:
                self._models.popitem(last=False)
        else:
            self._models.move_to_end(sid)
        return model

    def _entry(self, entry: SceneEntry, source_xy, listener_xy, yaw: float) -> list:
        key = (
            entry.scene.scene_id,
            float(source_xy[0]),
            float(source_xy[1]),
            float(listener_xy[0]),
            float(listener_xy[1]),
            float(yaw),
        )
        hit = self._brirs.get(key)
        if hit is not None:
            self._brirs.move_to_end(key)
            return hit
        item = [self.model(entry).brir(source_xy, listener_xy, yaw), None]
        self._brirs[key] = item
        if len(self._brirs) > self._brir_cache:
            self._brirs.popitem(last=False)
        return item

    def brir(self, entry: SceneEntry, source_xy, listener_xy, yaw: float) -> BRIR:
        return self._entry(entry, source_xy, listener_xy, yaw)[0]

    def folded(self, entry: SceneEntry, source_xy, listener_xy, yaw: float) -> np.ndarray:
        """Folded spectrum of the BRIR (complex64), cached with it."""
        item = self._entry(entry, source_xy, listener_xy, yaw)
        if item[1] is None:
            item[1] = folded_spectrum(item[0].data, self.samples_per_step).astype(np.complex64)
        return item[1]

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
        ep = self._episodes[env_index]
        ep.clip, ep.clip_key, ep.clip_spectrum = np.asarray(clip, dtype=np.float32), clip_key, None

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
        if self.onset_mode == "steady" and len(ep.clip) == self.samples_per_step:
            if ep.clip_spectrum is None:
                ep.clip_spectrum = fft_module().rfft(ep.clip.astype(np.float64))
            audio = render_steady(
                ep.clip,
                None,
                k,
                self.samples_per_step,
                (ep.clip_spectrum, self.folded(ep.entry, ep.source, listener_xy, yaw)),
            )
        else:
            audio = render(
                ep.clip,
                self.brir(ep.entry, ep.source, listener_xy, yaw).data,
                k,
                self.samples_per_step,
                self.onset_mode,
            )
        self._audio[key] = audio
        if len(self._audio) > self._audio_cache:
            self._audio.popitem(last=False)
        return audio

    def heard_intensity(self, env_index: int, listener_xy, yaw: float, step: int) -> float:
        """:func:`intensity` of :meth:`heard` (the acoustic map's value at every low-level step);
        cached with a longer memory than the audio, 8 bytes an entry."""
        key = self._key(env_index, listener_xy, yaw, step)
        value = self._intensities.get(key)
        if value is not None:
            self._intensities.move_to_end(key)
            return value
        value = float(intensity(self.heard(env_index, listener_xy, yaw, step)))
        self._intensities[key] = value
        if len(self._intensities) > 16 * self._audio_cache:
            self._intensities.popitem(last=False)
        return value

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
                # the intensity from its own cache: the acoustic map usually asked for it already
                cached = (
                    spectrogram(audio),
                    self.heard_intensity(env, listener_xy[i], float(listener_yaw[i]), int(step[i])),
                )
                self._features[key] = cached
                if len(self._features) > 4 * self._audio_cache:
                    self._features.popitem(last=False)
            else:
                self._features.move_to_end(key)
            specs.append(cached[0])
            values.append(cached[1])
        return np.stack(specs), np.asarray(values, dtype=np.float32)
