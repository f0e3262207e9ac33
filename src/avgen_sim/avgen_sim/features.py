"""Audio features of one step, shared by perception, training and evaluation (one definition).

- :func:`spectrogram`: |STFT| (n_fft 512, hop 160, window 400 Hann, centred, zero padded) per
  ear, mean-pooled over 4 x 4 blocks (zero padded at the edges, as skimage's block_reduce),
  log1p -> (65, 26, 2) for 1 s at 16 kHz, (65, 69, 2) at 44.1 kHz (SoundSpaces / AV-WaN).
- :func:`interaural_coherence`: the interaural phase the magnitudes drop, as the real and imaginary
  parts of the left-right cross-spectrum over the same 4 x 4 blocks, normalised by the ears'
  energies -> (65, frames/4, 2) in [-1, 1]; not an agent input (the localisation probe measures it).
- :func:`intensity`: AV-WaN's acoustic-map value: mean square over 150 samples of both ears,
  starting at the first sample whose magnitude exceeds 10 % of the peak.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.fft
from numpy.lib.stride_tricks import sliding_window_view

N_FFT = 512
HOP = 160
WIN = 400
POOL = 4
INTENSITY_SAMPLES = 150
INTENSITY_THRESHOLD = 0.1


@functools.lru_cache(maxsize=8)
def _window() -> np.ndarray:
    w = np.zeros(N_FFT)
    start = (N_FFT - WIN) // 2  # the window is centred in the FFT frame, as librosa does
    w[start : start + WIN] = np.hanning(WIN + 1)[:-1]  # periodic Hann
    return w


def stft(audio: np.ndarray) -> np.ndarray:
    """Complex STFT of (..., samples) -> (..., 257, frames), centred frames with zero padding."""
    audio = np.asarray(audio, dtype=np.float64)
    pad = N_FFT // 2
    padded = np.zeros((*audio.shape[:-1], audio.shape[-1] + 2 * pad))
    padded[..., pad:-pad] = audio
    frames = sliding_window_view(padded, N_FFT, axis=-1)[..., ::HOP, :]  # a view: no copy
    return scipy.fft.rfft(frames * _window(), axis=-1).swapaxes(-1, -2)


def stft_magnitude(audio: np.ndarray) -> np.ndarray:
    """|STFT| of (..., samples) -> (..., 257, frames)."""
    return np.abs(stft(audio))


def block_mean(x: np.ndarray, block: int = POOL) -> np.ndarray:
    """Mean over block x block tiles of the last two axes, zero padding partial tiles."""
    *lead, h, w = x.shape
    H, W = -(-h // block), -(-w // block)
    padded = np.zeros((*lead, H * block, W * block), dtype=x.dtype)
    padded[..., :h, :w] = x
    return padded.reshape(*lead, H, block, W, block).sum(axis=(-3, -1)) / (block * block)


def spectrogram(audio: np.ndarray) -> np.ndarray:
    """(2, samples) binaural audio (or (B, 2, samples)) -> (65, frames/4, 2) float32 features."""
    audio = np.asarray(audio)
    if audio.shape[-2] != 2:
        raise ValueError(f"binaural audio must have 2 channels on axis -2, got shape {audio.shape}")
    pooled = np.log1p(block_mean(stft_magnitude(audio)))
    return np.moveaxis(pooled, -3, -1).astype(np.float32)


def interaural_coherence(audio: np.ndarray) -> np.ndarray:
    """(2, samples) binaural audio (or (B, 2, samples)) -> (65, frames/4, 2) float32: the complex
    coherence of the ears per block, whose angle is the interaural phase difference and whose
    magnitude says how consistent it is (1 for a single plane wave, near 0 in a diffuse field)."""
    audio = np.asarray(audio)
    if audio.shape[-2] != 2:
        raise ValueError(f"binaural audio must have 2 channels on axis -2, got shape {audio.shape}")
    spec = stft(audio)
    left, right = spec[..., 0, :, :], spec[..., 1, :, :]
    cross = block_mean(left * np.conj(right))
    energy = np.sqrt(block_mean(np.abs(left) ** 2) * block_mean(np.abs(right) ** 2))
    coherence = cross / np.maximum(energy, 1e-20)
    return np.stack([coherence.real, coherence.imag], axis=-1).astype(np.float32)


def intensity(audio: np.ndarray) -> float | np.ndarray:
    """AV-WaN acoustic intensity of (2, samples) audio, or of a batch (B, 2, samples)."""
    audio = np.asarray(audio)
    if not np.issubdtype(audio.dtype, np.floating):
        audio = audio.astype(np.float64)  # integer PCM: no overflow in abs()
    if audio.ndim == 2 and audio.shape[0] == 2:
        # One step's audio (every low-level step of training): the batch path's value (to the
        # last bit or two of the mean), 2-4 times faster, finding the onset in the input's precision.
        mag = np.maximum(np.abs(audio[0]), np.abs(audio[1]))
        peak = float(mag.max())
        if not peak > 0:
            return 0.0
        start = int(np.argmax(mag.astype(np.float64) > INTENSITY_THRESHOLD * peak))
        n = audio.shape[-1]
        idx = np.minimum(start + np.arange(INTENSITY_SAMPLES), n - 1)
        return float(np.mean(audio[:, idx].astype(np.float64) ** 2))
    audio = audio.astype(np.float64)
    batch = audio.reshape(-1, audio.shape[-2], audio.shape[-1])
    mag = np.abs(batch).max(axis=1)  # (B, samples): loudest ear per sample
    peak = mag.max(axis=1, keepdims=True)
    start = np.argmax(mag > INTENSITY_THRESHOLD * peak, axis=1)
    idx = np.minimum(start[:, None] + np.arange(INTENSITY_SAMPLES)[None, :], batch.shape[-1] - 1)
    seg = np.take_along_axis(batch, idx[:, None, :].repeat(batch.shape[1], axis=1), axis=2)
    value = np.mean(seg**2, axis=(1, 2))
    value = np.where(peak[:, 0] > 0, value, 0.0)
    return float(value[0]) if audio.ndim == 2 else value.reshape(audio.shape[:-2])
