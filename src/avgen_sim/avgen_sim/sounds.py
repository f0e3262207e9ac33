"""The sound bank: 102 source sounds in 26 families, synthesised deterministically from code.

Families are disjoint across the splits (73 train / 11 val / 18 test-unheard, as SoundSpaces),
so an agent evaluated on ``test`` sounds has never heard anything of those families. Every sound
is a 1 s clip (the looped source of an episode), loudness-normalised to the same RMS level.

:func:`load_sound_folder` brings in recorded sounds instead (any WAV / FLAC / OGG files):
resampled, mixed to mono, normalised the same way; unreadable or silent files are skipped with a
warning that names them.
"""

from __future__ import annotations

import hashlib
import logging
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avgen_sim import kernels
from avgen_sim.errors import SoundError
from avgen_sim.lazy import scipy_signal

log = logging.getLogger(__name__)

SAMPLE_RATE = 16000
CLIP_SECONDS = 1.0
TARGET_RMS = 0.1  # -20 dBFS
PEAK_LIMIT = 0.99
AUDIO_EXTENSIONS = (".wav", ".flac", ".ogg", ".oga")  # .oga: Ogg audio, as the freedesktop sound theme ships it


@dataclass(frozen=True)
class SoundSpec:
    sound_id: str
    family: str
    split: str  # train | val | test
    variant: int


# family -> (split, number of variants, category)
FAMILIES: dict[str, tuple[str, int, str]] = {
    # train: 18 families, 73 sounds
    "telephone": ("train", 5, "alarms and rings"),
    "alarm_beep": ("train", 4, "alarms and rings"),
    "siren": ("train", 4, "alarms and rings"),
    "doorbell": ("train", 4, "alarms and rings"),
    "male_voice": ("train", 4, "speech-like voices"),
    "female_voice": ("train", 4, "speech-like voices"),
    "piano": ("train", 4, "music and instruments"),
    "plucked_string": ("train", 4, "music and instruments"),
    "flute": ("train", 4, "music and instruments"),
    "drum_kit": ("train", 4, "music and instruments"),
    "car_engine": ("train", 4, "engines and machinery"),
    "vacuum_cleaner": ("train", 4, "engines and machinery"),
    "water_running": ("train", 4, "water and wind"),
    "wind": ("train", 4, "water and wind"),
    "footsteps": ("train", 4, "impacts and footsteps"),
    "door_knock": ("train", 4, "impacts and footsteps"),
    "songbird": ("train", 4, "birds and animals"),
    "dog_bark": ("train", 4, "birds and animals"),
    # val: 3 families, 11 sounds
    "cat_meow": ("val", 4, "birds and animals"),
    "clock_tick": ("val", 4, "impacts and footsteps"),
    "kettle_whistle": ("val", 3, "engines and machinery"),
    # test (unheard): 5 families, 18 sounds
    "cricket": ("test", 4, "birds and animals"),
    "keyboard_typing": ("test", 4, "impacts and footsteps"),
    "baby_cry": ("test", 4, "speech-like voices"),
    "synth_arpeggio": ("test", 3, "beeps and electronic sounds"),
    "rain": ("test", 3, "water and wind"),
}


def catalogue() -> list[SoundSpec]:
    out = []
    for family, (split, n, _) in FAMILIES.items():
        out.extend(SoundSpec(f"{family}_{v + 1}", family, split, v) for v in range(n))
    return out


def split_ids(split: str) -> list[str]:
    if split not in ("train", "val", "test"):
        raise SoundError(f"unknown sound split '{split}' (train, val or test)")
    return [s.sound_id for s in catalogue() if s.split == split]


def spec_of(sound_id: str) -> SoundSpec:
    for spec in catalogue():
        if spec.sound_id == sound_id:
            return spec
    raise SoundError(f"unknown sound id '{sound_id}' (see avgen_sim.sounds.catalogue())")


def family_of(sound_id: str) -> str:
    """The family of a bank sound; a sound that is not in the bank (a recording) is its own."""
    try:
        return spec_of(sound_id).family
    except SoundError:
        return sound_id


# -- synthesis helpers --------------------------------------------------------------------------
def _rng(family: str, variant: int) -> np.random.Generator:
    digest = hashlib.sha256(f"{family}/{variant}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def _t(sr: int, seconds: float = CLIP_SECONDS) -> np.ndarray:
    return np.arange(int(round(sr * seconds))) / sr


def _bursts(
    t: np.ndarray, period: float, duty: float, attack: float = 0.005, release: float = 0.02, offset: float = 0.0
) -> np.ndarray:
    """Periodic on/off envelope with smooth edges."""
    phase = np.mod(t - offset, period)
    on = duty * period
    env = np.clip(phase / attack, 0, 1) * np.clip((on - phase) / release, 0, 1)
    return env


def _decay(t: np.ndarray, onsets: np.ndarray, tau: float, attack: float = 0.002) -> np.ndarray:
    """Sum of exponentially decaying envelopes starting at ``onsets``."""
    env = np.zeros_like(t)
    for o in onsets:
        dt = t - o
        env += np.where(dt >= 0, np.minimum(dt / attack, 1.0) * np.exp(-np.maximum(dt, 0) / tau), 0.0)
    return env


def _band_noise(rng: np.random.Generator, n: int, sr: int, lo: float, hi: float, order: int = 4) -> np.ndarray:
    sos = scipy_signal().butter(order, [lo, min(hi, 0.45 * sr)], btype="band", fs=sr, output="sos")
    return scipy_signal().sosfilt(sos, rng.standard_normal(n + 2048))[2048:]


def _formants(excitation: np.ndarray, sr: int, formants: list[tuple[float, float]]) -> np.ndarray:
    out = np.zeros_like(excitation)
    for freq, bw in formants:
        if freq >= 0.45 * sr:
            continue
        r = np.exp(-np.pi * bw / sr)
        theta = 2 * np.pi * freq / sr
        out += scipy_signal().lfilter([1 - r], [1, -2 * r * np.cos(theta), r * r], excitation)
    return out


def _glottal(t: np.ndarray, f0: np.ndarray, sr: int) -> np.ndarray:
    """Band-limited sawtooth-like source following the pitch contour f0(t)."""
    phase = 2 * np.pi * np.cumsum(f0) / sr
    out = np.zeros_like(t)
    for k in range(1, 40):
        alive = (k * f0) < 0.45 * sr
        out += alive * np.sin(k * phase) / k
    return out


VOWELS = {  # F1, F2, F3 (Hz)
    "a": (730, 1090, 2440),
    "e": (530, 1840, 2480),
    "i": (270, 2290, 3010),
    "o": (570, 840, 2410),
    "u": (300, 870, 2240),
}


def _voice(
    t: np.ndarray, sr: int, rng: np.random.Generator, f0_base: float, syllables: int, scale: float = 1.0
) -> np.ndarray:
    n = len(t)
    bounds = np.sort(rng.uniform(0.05, 0.95, syllables * 2)).reshape(-1, 2)
    f0 = f0_base * (1 + 0.12 * np.sin(2 * np.pi * rng.uniform(1, 3) * t + rng.uniform(0, 6)))
    src = _glottal(t, f0, sr) + 0.05 * rng.standard_normal(n)
    out = np.zeros(n)
    for a, b in bounds:
        vowel = VOWELS[str(rng.choice(list(VOWELS)))]
        seg = (t >= a) & (t < b)
        env = np.sin(np.pi * np.clip((t - a) / max(b - a, 1e-3), 0, 1)) ** 0.6 * seg
        out += env * _formants(src, sr, [(f * scale, 80 + 0.06 * f) for f in vowel])
    return out


# -- one synthesiser per family -------------------------------------------------------------------
def _telephone(t, sr, rng, v):
    f1, f2 = [(440, 480), (350, 440), (620, 480), (950, 1400), (853, 960)][v]
    period, duty = [(0.5, 0.6), (0.4, 0.5), (0.25, 0.5), (0.6, 0.7), (0.33, 0.45)][v]
    tone = np.sin(2 * np.pi * f1 * t) + np.sin(2 * np.pi * f2 * t) + 0.3 * np.sin(2 * np.pi * 2 * f1 * t)
    warble = 1 + 0.3 * np.sign(np.sin(2 * np.pi * 20 * t)) if v % 2 == 0 else 1.0
    return tone * warble * _bursts(t, period, duty)


def _alarm_beep(t, sr, rng, v):
    f = [2800, 3400, 2000, 4000][v]
    period = [0.25, 0.125, 0.5, 0.2][v]
    sq = np.sign(np.sin(2 * np.pi * f * t)) * 0.6 + np.sin(2 * np.pi * f * t)
    sos = scipy_signal().butter(2, 0.45 * sr - 1, fs=sr, output="sos")
    return scipy_signal().sosfilt(sos, sq) * _bursts(t, period, 0.5)


def _siren(t, sr, rng, v):
    lo, hi, rate = [(600, 1300, 1.0), (700, 1600, 4.0), (500, 1100, 2.0), (900, 1800, 6.0)][v]
    f = (
        lo + (hi - lo) * (0.5 + 0.5 * np.sin(2 * np.pi * rate * t))
        if v % 2 == 0
        else lo + (hi - lo) * np.abs(2 * np.mod(rate * t, 1) - 1)
    )
    phase = 2 * np.pi * np.cumsum(f) / sr
    return np.sin(phase) + 0.35 * np.sin(2 * phase) + 0.15 * np.sin(3 * phase)


def _doorbell(t, sr, rng, v):
    notes = [(659, 523), (784, 659), (880, 698), (587, 440)][v]
    out = np.zeros_like(t)
    for i, f in enumerate(notes):
        env = _decay(t, np.array([0.05 + 0.45 * i]), 0.35)
        out += env * (
            np.sin(2 * np.pi * f * t) + 0.4 * np.sin(2 * np.pi * 2.76 * f * t) + 0.2 * np.sin(2 * np.pi * 5.4 * f * t)
        )
    return out


def _male_voice(t, sr, rng, v):
    return _voice(t, sr, rng, [105, 120, 135, 95][v], syllables=3 + v % 2)


def _female_voice(t, sr, rng, v):
    return _voice(t, sr, rng, [200, 220, 245, 185][v], syllables=3 + v % 2, scale=1.15)


def _piano(t, sr, rng, v):
    base = [261.6, 329.6, 392.0, 220.0][v]
    steps = [[0, 4, 7, 12], [0, 3, 7, 10], [0, 5, 9, 12], [0, 2, 4, 7]][v]
    out = np.zeros_like(t)
    for i, st in enumerate(steps):
        f = base * 2 ** (st / 12)
        env = _decay(t, np.array([0.02 + 0.24 * i]), 0.4)
        for k in range(1, 8):
            fk = k * f * np.sqrt(1 + 0.0004 * k * k)
            if fk < 0.45 * sr:
                out += env * np.sin(2 * np.pi * fk * t) * (0.8**k) * np.exp(-t * 0.5 * k)
    return out


def _plucked_string(t, sr, rng, v):
    out = np.zeros(len(t))
    notes = [[196, 247, 294], [165, 220, 277], [147, 185, 220, 294], [110, 165, 220]][v]
    for i, f in enumerate(notes):
        start = int((0.02 + 0.3 * i) * sr)
        period = int(sr / f)
        buf = rng.uniform(-1, 1, period)
        n = len(t) - start
        y = np.zeros(n)
        for j in range(n):  # Karplus-Strong (short; fine at setup)
            y[j] = buf[j % period]
            buf[j % period] = 0.996 * 0.5 * (buf[j % period] + buf[(j + 1) % period])
        out[start:] += y
    return out


def _flute(t, sr, rng, v):
    notes = [[523, 587, 659], [784, 698], [440, 494, 523, 587], [659, 784, 880]][v]
    out = np.zeros_like(t)
    bounds = np.linspace(0, 1, len(notes) + 1)
    for i, f in enumerate(notes):
        seg = (t >= bounds[i]) & (t < bounds[i + 1])
        vib = 1 + 0.01 * np.sin(2 * np.pi * 5.5 * t)
        phase = 2 * np.pi * np.cumsum(f * vib) / sr
        env = np.clip((t - bounds[i]) / 0.04, 0, 1) * np.clip((bounds[i + 1] - t) / 0.04, 0, 1) * seg
        out += env * (np.sin(phase) + 0.25 * np.sin(2 * phase) + 0.1 * np.sin(3 * phase))
    return out + 0.03 * _band_noise(rng, len(t), sr, 1000, 6000)


def _drum_kit(t, sr, rng, v):
    bpm = [120, 100, 140, 90][v]
    beat = 60.0 / bpm
    out = np.zeros_like(t)
    for k, onset in enumerate(np.arange(0.0, 1.0, beat / 2)):
        dt = t - onset
        live = dt >= 0
        if k % 4 == 0:  # kick
            f = 50 + 100 * np.exp(-np.maximum(dt, 0) / 0.03)
            out += live * np.sin(2 * np.pi * np.cumsum(f) / sr) * np.exp(-np.maximum(dt, 0) / 0.15)
        elif k % 4 == 2:  # snare
            out += live * 0.6 * _band_noise(rng, len(t), sr, 300, 5000) * np.exp(-np.maximum(dt, 0) / 0.08)
        out += live * 0.25 * _band_noise(rng, len(t), sr, 6000, 7900) * np.exp(-np.maximum(dt, 0) / 0.02)
    return out


def _car_engine(t, sr, rng, v):
    fire = [32, 45, 28, 55][v]
    out = np.zeros_like(t)
    jitter = 1 + 0.02 * np.sin(2 * np.pi * 3.1 * t)
    phase = 2 * np.pi * np.cumsum(fire * jitter) / sr
    for k in range(1, 30):
        out += np.sin(k * phase + rng.uniform(0, 6)) / k**0.7
    return out * (1 + 0.3 * np.sin(phase / 2)) + 0.3 * _band_noise(rng, len(t), sr, 80, 1200)


def _vacuum_cleaner(t, sr, rng, v):
    whine = [900, 1200, 750, 1500][v]
    noise = _band_noise(rng, len(t), sr, 200, 6000)
    return noise + 0.4 * np.sin(2 * np.pi * whine * t) + 0.2 * np.sin(2 * np.pi * 100 * t)


def _water_running(t, sr, rng, v):
    base = _band_noise(rng, len(t), sr, [400, 800, 300, 1200][v], [4000, 7000, 3000, 7500][v])
    out = base * (0.6 + 0.4 * np.abs(_band_noise(rng, len(t), sr, 2, 20, 2)) * 8)
    for onset in rng.uniform(0, 0.98, [25, 40, 15, 60][v]):  # bubbles: short rising chirps
        dt = np.maximum(t - onset, 0)
        f = rng.uniform(500, 2500) * (1 + 8 * dt)
        out += (t >= onset) * 0.5 * np.sin(2 * np.pi * f * dt) * np.exp(-dt / 0.01)
    return out


def _wind(t, sr, rng, v):
    noise = rng.standard_normal(len(t) + 4096)
    cutoff = [300, 600, 900, 450][v]
    sos = scipy_signal().butter(2, cutoff, fs=sr, output="sos")
    low = scipy_signal().sosfilt(sos, noise)[4096:]
    gust = 0.5 + 0.5 * np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * t + rng.uniform(0, 6)) ** 2
    whistle = 0.05 * np.sin(2 * np.pi * (cutoff * 2 + 200 * np.sin(2 * np.pi * 0.7 * t)) * t)
    return low * gust + whistle


def _footsteps(t, sr, rng, v):
    rate = [1.8, 2.2, 1.5, 2.6][v]
    onsets = np.arange(0.05, 1.0, 1 / rate)
    thud = _band_noise(rng, len(t), sr, 40, [400, 900, 300, 1500][v])
    click = _band_noise(rng, len(t), sr, 2000, 6000)
    return thud * _decay(t, onsets, 0.04) + 0.3 * click * _decay(t, onsets + 0.01, 0.01)


def _door_knock(t, sr, rng, v):
    n = [2, 3, 4, 3][v]
    onsets = 0.1 + np.arange(n) * [0.18, 0.14, 0.12, 0.22][v]
    f = [180, 240, 150, 300][v]
    tone = np.sin(2 * np.pi * f * t) + 0.5 * np.sin(2 * np.pi * 2.3 * f * t)
    return (tone + 0.5 * _band_noise(rng, len(t), sr, 500, 4000)) * _decay(t, onsets, 0.03)


def _songbird(t, sr, rng, v):
    out = np.zeros_like(t)
    for onset in np.arange(0.05, 0.95, [0.12, 0.09, 0.2, 0.07][v]):
        dur = rng.uniform(0.04, 0.08)
        dt = t - onset
        seg = (dt >= 0) & (dt < dur)
        f0 = rng.uniform(2500, 5000)
        f = f0 * (1 + 0.3 * np.sin(2 * np.pi * rng.uniform(20, 60) * np.clip(dt, 0, dur)))
        phase = 2 * np.pi * np.cumsum(f * seg) / sr
        out += seg * np.sin(phase) * np.sin(np.pi * np.clip(dt / dur, 0, 1))
    return out


def _dog_bark(t, sr, rng, v):
    out = np.zeros_like(t)
    n = [2, 3, 1, 2][v]
    for i in range(n):
        onset = 0.08 + i * 0.32
        dur = rng.uniform(0.12, 0.2)
        dt = t - onset
        seg = (dt >= 0) & (dt < dur)
        f0 = [450, 350, 550, 300][v] * (1 + 0.4 * np.exp(-np.maximum(dt, 0) / 0.05))
        src = _glottal(t, f0, sr) + 0.6 * rng.standard_normal(len(t))
        env = seg * np.sin(np.pi * np.clip(dt / dur, 0, 1)) ** 0.5
        out += env * _formants(src, sr, [(800, 200), (1700, 250), (3000, 300)])
    return out


def _cat_meow(t, sr, rng, v):
    dur = [0.7, 0.5, 0.85, 0.6][v]
    f0 = [550, 650, 480, 720][v] * (1 + 0.35 * np.sin(np.pi * np.clip(t / dur, 0, 1)))
    src = _glottal(t, f0, sr)
    env = (t < dur) * np.sin(np.pi * np.clip(t / dur, 0, 1)) ** 0.7
    f1 = 700 + 600 * np.clip(t / dur, 0, 1)
    return env * (_formants(src, sr, [(float(f1.mean()), 150), (1900, 200), (3400, 300)]))


def _clock_tick(t, sr, rng, v):
    rate = [2.0, 4.0, 1.0, 3.0][v]
    f = [2500, 3200, 1800, 4200][v]
    onsets = np.arange(0.02, 1.0, 1 / rate)
    return np.sin(2 * np.pi * f * t) * _decay(t, onsets, 0.006, attack=0.0005) + 0.3 * _band_noise(
        rng, len(t), sr, 3000, 7000
    ) * _decay(t, onsets, 0.003, attack=0.0005)


def _kettle_whistle(t, sr, rng, v):
    f = [1800, 2400, 3000][v] * (1 + 0.05 * t + 0.01 * np.sin(2 * np.pi * 6 * t))
    phase = 2 * np.pi * np.cumsum(f) / sr
    return np.sin(phase) * (0.7 + 0.3 * np.sin(2 * np.pi * 9 * t)) + 0.3 * _band_noise(rng, len(t), sr, 1500, 4500)


def _cricket(t, sr, rng, v):
    f = [4500, 5200, 3800, 6000][v]
    chirp = _bursts(t, [0.25, 0.18, 0.4, 0.12][v], 0.4)
    pulses = _bursts(t, 1 / [60, 80, 45, 100][v], 0.5, 0.001, 0.002)
    return np.sin(2 * np.pi * f * t) * chirp * pulses


def _keyboard_typing(t, sr, rng, v):
    n = [8, 12, 6, 15][v]
    onsets = np.sort(rng.uniform(0.02, 0.97, n))
    click = _band_noise(rng, len(t), sr, [1500, 2500, 1000, 3000][v], 7500)
    body = _band_noise(rng, len(t), sr, 200, 800)
    return click * _decay(t, onsets, 0.004, attack=0.0003) + 0.5 * body * _decay(t, onsets, 0.015)


def _baby_cry(t, sr, rng, v):
    f0 = [420, 480, 380, 520][v] * (1 + 0.08 * np.sin(2 * np.pi * 7 * t) + 0.15 * np.sin(np.pi * t))
    src = _glottal(t, f0, sr) + 0.1 * rng.standard_normal(len(t))
    env = _bursts(t, [0.6, 0.5, 0.8, 0.45][v], 0.75, 0.03, 0.08)
    return env * _formants(src, sr, [(1000, 150), (2600, 250), (4000, 300)])


def _synth_arpeggio(t, sr, rng, v):
    base = [220.0, 330.0, 277.2][v]
    steps = [0, 4, 7, 11, 12, 11, 7, 4]
    out = np.zeros_like(t)
    for i, st in enumerate(steps):
        f = base * 2 ** (st / 12)
        seg = (t >= i / 8) & (t < (i + 1) / 8)
        saw = 2 * np.mod(f * t, 1) - 1 if v != 1 else np.sign(np.sin(2 * np.pi * f * t))
        out += seg * saw * np.exp(-np.mod(t, 1 / 8) / 0.06)
    return scipy_signal().sosfilt(scipy_signal().butter(2, 3000, fs=sr, output="sos"), out)


def _rain(t, sr, rng, v):
    out = 0.5 * _band_noise(rng, len(t), sr, 1000, 7500)
    for onset in rng.uniform(0, 1, [150, 300, 80][v]):
        dt = np.maximum(t - onset, 0)
        out += (
            (t >= onset)
            * rng.uniform(0.3, 1.0)
            * np.sin(2 * np.pi * rng.uniform(2000, 6000) * dt)
            * np.exp(-dt / 0.002)
        )
    return out


SYNTHS: dict[str, Callable] = {name: globals()[f"_{name}"] for name in FAMILIES}


def normalise(x: np.ndarray, rms: float = TARGET_RMS) -> np.ndarray:
    """Scale to the common RMS level (then down if the peak would clip)."""
    x = np.asarray(x, dtype=np.float64)
    x = x - x.mean()
    level = np.sqrt(np.mean(x * x))
    if not level > 1e-9:
        raise SoundError("sound is silent")
    x = x * (rms / level)
    peak = np.max(np.abs(x))
    if peak > PEAK_LIMIT:
        x = x * (PEAK_LIMIT / peak)
    return x.astype(np.float32)


def synthesise(sound_id: str, sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """The 1 s clip of a sound-bank sound (float32, normalised); deterministic."""
    spec = spec_of(sound_id)
    t = _t(sample_rate)
    x = SYNTHS[spec.family](t, sample_rate, _rng(spec.family, spec.variant), spec.variant)
    return normalise(_loop_fade(x, sample_rate))


def _loop_fade(x: np.ndarray, sample_rate: int) -> np.ndarray:
    """4 ms fades in and out (float64): loop-friendly, no click where the clip wraps around."""
    fade = int(0.004 * sample_rate)
    ramp = np.linspace(0.0, 1.0, fade)
    x = np.asarray(x, dtype=np.float64)
    x[:fade] *= ramp
    x[-fade:] *= ramp[::-1]
    return x


# -- generated sources (training-time domain randomisation) --------------------------------------
GENERATED_PREFIX = "generated:"


def random_source(rng: np.random.Generator, sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """A 1 s source sound of no family, drawn from ``rng``: an excitation (noise, a harmonic tone
    with a random pitch contour, impulses or a chirp, sometimes two layered), shaped by a random
    spectral envelope and a random temporal envelope, loop-faded and normalised as the bank is.

    Training on sounds the network cannot recognise keeps it from tying distance and direction to
    the 73 training sounds' spectra (AV-WaN trained on them: SR 40 % with them, 18 % with unheard ones). These
    sounds come from the training process's own generator, never from the val or test families."""
    t = _t(sample_rate)
    n = len(t)
    nyq = 0.45 * sample_rate

    def excitation(kind: int) -> np.ndarray:
        if kind == 0:  # broadband noise
            return rng.standard_normal(n)
        if kind == 1:  # harmonic tone: random pitch, glide and vibrato, random partial roll-off
            f0 = np.exp(rng.uniform(np.log(70.0), np.log(1800.0)))
            glide = np.exp(rng.uniform(-0.7, 0.7) * t)
            vib = 1 + rng.uniform(0, 0.06) * np.sin(2 * np.pi * rng.uniform(0.5, 8) * t + rng.uniform(0, 6.3))
            f = f0 * glide * vib
            phase = 2 * np.pi * np.cumsum(f) / sample_rate
            rolloff = rng.uniform(0.3, 2.0)
            partials = int(nyq // f0)
            amps, offsets = np.empty(partials), np.empty(partials)
            for k in range(1, partials + 1):  # the generator's order: amplitude, then phase offset
                amps[k - 1] = rng.uniform(0.2, 1.0) / k**rolloff
                offsets[k - 1] = rng.uniform(0, 6.3)
            return harmonic_partials(phase, f, nyq, amps, offsets)
        if kind == 2:  # impulses: clicks or knocks at a random rate, each a short decaying noise
            out = np.zeros(n)
            count = int(rng.integers(2, 40))
            tau = rng.uniform(0.001, 0.05)
            tail = np.exp(-np.arange(int(min(n, 6 * tau * sample_rate) + 1)) / (tau * sample_rate))
            for onset in rng.integers(0, n, count):
                seg = tail[: n - onset] * rng.standard_normal(min(len(tail), n - onset))
                out[onset : onset + len(seg)] += seg
            return out
        lo, hi = np.exp(rng.uniform(np.log(100.0), np.log(nyq), 2))  # kind 3: a sweep, up or down, repeated
        reps = int(rng.integers(1, 6))
        frac = np.mod(t * reps, 1.0)
        f = lo * (hi / lo) ** frac
        return np.sin(2 * np.pi * np.cumsum(f) / sample_rate)

    x = excitation(int(rng.integers(4)))
    if rng.random() < 0.3:

        def unit(y: np.ndarray) -> np.ndarray:
            return y / (np.std(y) + 1e-12)

        x = unit(x) + rng.uniform(0.1, 1.0) * unit(excitation(int(rng.integers(4))))
    # spectral envelope: a tilt (dB per octave) and up to 4 bumps or notches on a log-frequency axis
    spectrum = np.fft.rfft(x)
    freqs = np.maximum(np.fft.rfftfreq(n, 1.0 / sample_rate), 20.0)
    octaves = np.log2(freqs / 1000.0)
    gain_db = rng.uniform(-9.0, 3.0) * octaves
    for _ in range(int(rng.integers(0, 5))):
        gain_db += rng.uniform(-18.0, 18.0) * np.exp(
            -0.5 * ((octaves - rng.uniform(-3.0, 2.9)) / rng.uniform(0.15, 1.2)) ** 2
        )
    lo, hi = np.exp(rng.uniform(np.log(40.0), np.log(600.0))), np.exp(rng.uniform(np.log(2500.0), np.log(nyq)))
    band = 1.0 / (1.0 + (lo / freqs) ** 4) / (1.0 + (freqs / hi) ** 4)
    x = np.fft.irfft(spectrum * 10 ** (gain_db / 20) * band, n)
    # temporal envelope: steady, amplitude-modulated or bursts
    mode = int(rng.integers(3))
    if mode == 1:
        x *= 1 - rng.uniform(0.2, 1.0) * 0.5 * (1 + np.sin(2 * np.pi * rng.uniform(0.5, 25) * t + rng.uniform(0, 6.3)))
    elif mode == 2:
        period = rng.uniform(0.08, 1.0)
        x *= _bursts(t, period, rng.uniform(0.15, 0.9), release=min(0.05, 0.1 * period), offset=rng.uniform(0, period))
    try:
        return normalise(_loop_fade(x, sample_rate))
    except SoundError:  # a burst envelope that missed every impulse: broadband noise instead
        return normalise(rng.standard_normal(n))


def harmonic_partials(
    phase: np.ndarray, f: np.ndarray, nyq: float, amps: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """sum_k amps[k-1] * sin(k * phase + offsets[k-1]) over the partials k below ``nyq`` at each
    sample's frequency ``f``: a generated tone. The reference draws one sine per partial and
    sample (about 30 x 16,000 on average); the kernel rotates the partials' phasors instead."""
    out = np.zeros(len(phase))
    if kernels.compiled():
        _harmonic_kernel(phase, f, float(nyq), amps, np.cos(offsets), np.sin(offsets), out)
        return out
    for k in range(1, len(amps) + 1):
        out += amps[k - 1] * (k * f < nyq) * np.sin(k * phase + offsets[k - 1])
    return out


@kernels.jit
def _harmonic_kernel(phase, f, nyq, amps, cos_off, sin_off, out):
    """:func:`harmonic_partials` per sample: sin and cos of k * phase by rotation (k multiplications
    of e^(i phase)), expanded with the offset's sine and cosine. Agrees with the reference to about
    k ulps of the partial's amplitude."""
    for i in range(phase.shape[0]):
        c1, s1 = np.cos(phase[i]), np.sin(phase[i])
        ck, sk = c1, s1
        acc = 0.0
        for k in range(1, amps.shape[0] + 1):
            if k * f[i] >= nyq:
                break  # f > 0: every higher partial is above nyq too
            acc += amps[k - 1] * (sk * cos_off[k - 1] + ck * sin_off[k - 1])
            ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
        out[i] = acc


def _warm_up_kernels() -> None:
    t = np.linspace(0.0, 1.0, 8)
    harmonic_partials(t, np.full(8, 100.0), 400.0, np.ones(3), np.zeros(3))


kernels.register_warm_up(__name__, _warm_up_kernels)


class SoundBank:
    """Clips by id: the synthesised bank and/or a folder of recordings; cached in memory."""

    def __init__(self, sample_rate: int = SAMPLE_RATE, folder: str | Path | None = None) -> None:
        self.sample_rate = sample_rate
        self._clips: dict[str, np.ndarray] = {}
        self.folder_ids: list[str] = []
        if folder is not None:
            clips = load_sound_folder(folder, sample_rate)
            self._clips.update(clips)
            self.folder_ids = sorted(clips)

    def clip(self, sound_id: str) -> np.ndarray:
        clip = self._clips.get(sound_id)
        if clip is None:
            clip = self._clips[sound_id] = synthesise(sound_id, self.sample_rate)
        return clip

    def ids(self, split: str | None = None) -> list[str]:
        if split is None:
            return [s.sound_id for s in catalogue()] + self.folder_ids
        if split == "folder":
            return list(self.folder_ids)
        return split_ids(split)


# -- files ----------------------------------------------------------------------------------------
MAX_SOUND_SECONDS = 300.0  # a source sound is looped: minutes are plenty, and a 10-hour file is refused unread
MAX_SOUND_SAMPLES = int(MAX_SOUND_SECONDS * 48000 * 2)  # 5 min of 48 kHz stereo: 230 MB as float64, at most
SOUND_RATES = (1000, 384000)  # Hz: what recorders write; outside, resampling is absurd


def read_audio(path: str | Path, sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """Mono float32 at ``sample_rate``, normalised; SoundError naming the file if unusable. The
    header is checked (length, rate, channels) before any sample is read, so memory stays bounded."""
    import soundfile

    path = Path(path)

    def first_line(exc: Exception) -> str:
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__

    try:
        info = soundfile.info(str(path))
        rate, frames, channels = int(info.samplerate), int(info.frames), int(info.channels)
        if not SOUND_RATES[0] <= rate <= SOUND_RATES[1]:
            raise SoundError(f"{path}: sample rate {rate} Hz is outside {SOUND_RATES[0]}..{SOUND_RATES[1]} Hz")
        if frames / rate > MAX_SOUND_SECONDS or frames * channels > MAX_SOUND_SAMPLES:
            raise SoundError(
                f"{path}: audio file is too long ({frames / rate:.0f} s, {channels} channel(s)); a source sound "
                f"may last {MAX_SOUND_SECONDS:.0f} s at most: cut it"
            )
        data, rate = soundfile.read(str(path), dtype="float64", always_2d=True, frames=frames)
    except SoundError:
        raise
    except Exception as exc:  # soundfile raises LibsndfileError / RuntimeError / TypeError
        raise SoundError(f"{path}: cannot read audio ({first_line(exc)})") from None
    if data.size == 0:
        raise SoundError(f"{path}: audio file is empty")
    if not np.isfinite(data).all():
        bad = int(np.count_nonzero(~np.isfinite(data)))
        raise SoundError(f"{path}: audio file has {bad} NaN or Inf samples")
    mono = data.mean(axis=1)
    if rate != sample_rate:
        g = np.gcd(int(rate), int(sample_rate))
        mono = scipy_signal().resample_poly(mono, sample_rate // g, int(rate) // g)
    try:
        return normalise(mono)
    except SoundError:
        raise SoundError(f"{path}: audio file is silent") from None


def load_sound_folder(folder: str | Path, sample_rate: int = SAMPLE_RATE) -> dict[str, np.ndarray]:
    """Every WAV / FLAC / OGG file under ``folder`` (sound id = path relative to it, no suffix).

    Unusable files are skipped with a warning naming them; a folder with no usable sound is an
    error.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise SoundError(f"{folder}: sound folder not found")
    clips: dict[str, np.ndarray] = {}
    skipped: list[str] = []
    for path in sorted(p for p in folder.rglob("*") if p.suffix.lower() in AUDIO_EXTENSIONS and p.is_file()):
        try:
            clip = read_audio(path, sample_rate)
        except SoundError as exc:
            warnings.warn(f"skipping {exc}", stacklevel=2)
            log.warning("skipping %s", exc)
            skipped.append(str(exc).removeprefix(f"{folder}/"))
            continue
        clips[str(path.relative_to(folder).with_suffix(""))] = clip
    if not clips:
        why = f" ({'; '.join(skipped[:3])}{'; ...' if len(skipped) > 3 else ''})" if skipped else ""
        raise SoundError(f"{folder}: no usable WAV / FLAC / OGG files in the sound folder{why}")
    return clips


def write_wav(path: str | Path, audio: np.ndarray, sample_rate: int) -> Path:
    """Write float32 audio (N,) or (channels, N) as a WAV file (float32 samples)."""
    import soundfile

    audio = np.asarray(audio, dtype=np.float32)
    soundfile.write(str(path), audio.T if audio.ndim == 2 else audio, sample_rate, subtype="FLOAT")
    return Path(path)
