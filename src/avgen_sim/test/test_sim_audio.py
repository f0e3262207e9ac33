"""Audio observations, features, the sound bank and measured HRTFs."""

from __future__ import annotations

import warnings

import h5py
import numpy as np
import pytest
import soundfile
from scipy import signal

from avgen_sim import sounds
from avgen_sim.acoustics import AcousticConfig, BRIRModel
from avgen_sim.audio import AudioRenderer, render, render_onset, render_steady
from avgen_sim.env import BatchedNavEnv, EnvConfig
from avgen_sim.episodes import load_split
from avgen_sim.errors import SoundError
from avgen_sim.features import block_mean, intensity, interaural_coherence, spectrogram, stft_magnitude
from avgen_sim.hrtf import SofaHRTF
from avgen_sim.scene import WALL, Room, Scene
from avgen_sim.world import SceneLibrary

FS = 16000


def room_scene() -> Scene:
    t, lx, ly, h = 0.1, 6.0, 4.0, 2.7
    walls = np.array(
        [[-t, -t, lx + t, 0, 0, h], [-t, ly, lx + t, ly + t, 0, h], [-t, 0, 0, ly, 0, h], [lx, 0, lx + t, ly, 0, h]]
    )
    return Scene(
        "room",
        (-t, -t, lx + t, ly + t),
        h,
        walls,
        np.full(4, WALL),
        ["wall"] * 4,
        rooms=[Room("room", "room", 0, 0, lx, ly)],
    )


@pytest.fixture(scope="module")
def rir():
    return BRIRModel(room_scene()).brir((1.0, 1.0), (5.0, 3.0), 0.5).data


def test_spectrogram_shapes_as_soundspaces():
    assert spectrogram(np.zeros((2, 16000), np.float32)).shape == (65, 26, 2)
    assert spectrogram(np.zeros((2, 44100), np.float32)).shape == (65, 69, 2)
    assert spectrogram(np.zeros((3, 2, 16000), np.float32)).shape == (3, 65, 26, 2)


def test_stft_matches_scipy_reference():
    x = np.random.default_rng(0).standard_normal(16000)
    window = signal.get_window("hann", 400)
    _, _, ref = signal.stft(
        x,
        fs=FS,
        window=window,
        nperseg=400,
        noverlap=400 - 160,
        nfft=512,
        boundary="zeros",
        padded=False,
        detrend=False,
        return_onesided=True,
    )
    ref = np.abs(ref) * window.sum()  # scipy scales by 1 / sum(window)
    ours = stft_magnitude(x)
    n = min(ours.shape[1], ref.shape[1]) - 2  # scipy pads by 200, we by 256: interior frames agree
    assert ours.shape == (257, 101)
    assert np.allclose(ours[:, 1:n], ref[:, 1:n], rtol=1e-6, atol=1e-6)


def test_interaural_coherence_reads_the_interaural_delay():
    """A sound that reaches the left ear 8 samples (0.5 ms) earlier: coherence magnitude about 1 and
    the phase of each block the delay's, 2 pi f tau; in a diffuse field (independent ears) about 0."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal(16000 + 8)
    delayed = np.stack([x[8:], x[:-8]])  # the right ear hears 8 samples later
    c = interaural_coherence(delayed)
    assert c.shape == (65, 26, 2) and interaural_coherence(np.stack([delayed] * 3)).shape == (3, 65, 26, 2)
    z = c[..., 0] + 1j * c[..., 1]
    low = slice(1, 8)  # blocks of 4 bins up to 1 kHz, inner frames
    assert np.all(np.abs(z[low, 2:-2]) > 0.8)
    f = (np.arange(65) * 4 + 1.5) * FS / 512  # block-centre frequencies
    expected = np.angle(np.exp(2j * np.pi * f[low, None] * 8 / FS))
    assert np.allclose(np.angle(z[low, 2:-2]), expected, atol=0.15)
    diffuse = interaural_coherence(rng.standard_normal((2, 16000)))
    assert np.abs(diffuse[..., 0] + 1j * diffuse[..., 1])[:64, 2:-2].mean() < 0.4  # the last block is 1 bin
    assert np.all(interaural_coherence(np.zeros((2, 16000))) == 0)  # silence: no phase, no NaN
    with pytest.raises(ValueError, match="2 channels"):
        interaural_coherence(np.zeros((3, 16000)))


def test_block_mean_pads_partial_tiles_with_zeros_and_log1p():
    x = np.arange(30, dtype=np.float64).reshape(5, 6)
    pooled = block_mean(x)
    assert pooled.shape == (2, 2)
    assert pooled[0, 0] == pytest.approx(x[:4, :4].mean())
    assert pooled[1, 1] == pytest.approx(x[4:, 4:].sum() / 16)
    audio = np.random.default_rng(1).standard_normal((2, 16000))
    assert np.allclose(spectrogram(audio)[..., 0], np.log1p(block_mean(stft_magnitude(audio[0]))), atol=1e-5)


def test_intensity_is_av_wan_mean_square_after_onset():
    audio = np.zeros((2, 16000))
    audio[0, 1000:1300] = 0.05
    audio[1, 1200:1250] = 0.5  # the peak; 10 % of it is 0.05, which the 0.05 plateau does not exceed
    audio[0, 1100] = 0.2
    start = 1100  # first sample whose magnitude exceeds 10 % of the peak (0.05)
    expected = np.mean(audio[:, start : start + 150] ** 2)
    assert intensity(audio) == pytest.approx(expected)
    batch = np.stack([audio, 2 * audio])
    assert np.allclose(intensity(batch), [expected, 4 * expected])
    assert intensity(np.zeros((2, 100))) == 0.0


def test_intensity_of_one_step_matches_the_batch_path():
    """The single-step fast path and the batch path are one definition (to rounding)."""
    rng = np.random.default_rng(4)
    for k in range(40):
        decay = np.exp(-np.arange(16000) / rng.uniform(200, 9000))
        audio = (rng.standard_normal((2, 16000)) * decay).astype(np.float32)
        audio[:, : rng.integers(0, 16000)] = 0.0
        if k == 0:
            audio[:, :15950] = 0.0  # onset in the last 150 samples: the window repeats the last sample
        assert intensity(audio) == pytest.approx(float(intensity(audio[None])[0]), rel=1e-12, abs=0.0)


def brute_force_steady(clip: np.ndarray, rir: np.ndarray, samples: int) -> np.ndarray:
    """A 1 s clip looped for long enough that the RIR has fully built up, then one second of it."""
    reps = int(np.ceil(rir.shape[1] / samples)) + 2
    full = np.stack([np.convolve(np.tile(clip, reps + 1), h) for h in rir])
    return full[:, reps * samples : (reps + 1) * samples]


def test_steady_state_equals_a_long_looped_convolution(rir):
    clip = sounds.synthesise("telephone_1")
    ours = render_steady(clip, rir, 0, FS)
    ref = brute_force_steady(clip, rir, FS)
    assert np.allclose(ours, ref, atol=1e-5)
    assert np.array_equal(render_steady(clip, rir, 7, FS), ours)  # a 1 s loop sounds the same every step


def test_steady_state_with_longer_recordings(rir):
    clip = np.random.default_rng(3).standard_normal(int(1.5 * FS)).astype(np.float32)
    for step in (0, 1, 4):
        ours = render_steady(clip, rir, step, FS)
        idx = np.mod(np.arange(step * FS - (rir.shape[1] - 1), (step + 1) * FS), len(clip))
        ref = np.stack([np.convolve(clip[idx], h, mode="valid") for h in rir])
        assert np.allclose(ours, ref, atol=1e-4)


def test_steady_has_no_silent_onset_soundspaces_does(rir):
    clip = sounds.synthesise("vacuum_cleaner_1")
    delay = int(np.hypot(4.0, 2.0) / 343.0 * FS)  # direct path: 4.47 m
    steady = render(clip, rir, 0, FS, "steady")
    onset = render(clip, rir, 0, FS, "soundspaces")
    assert np.abs(onset[:, : delay - 10]).max() < 1e-6
    assert np.abs(steady[:, : delay - 10]).max() > 1e-3
    assert np.allclose(render_onset(clip, rir, 0, FS), np.stack([np.convolve(clip, h)[:FS] for h in rir]), atol=1e-5)
    with pytest.raises(ValueError, match="onset_mode"):
        render(clip, rir, 0, FS, "sometimes")


def test_env_audio_observations_use_the_shared_features():
    library = SceneLibrary()
    eps = load_split("val_unheard")[:2]
    env = BatchedNavEnv(
        library,
        eps,
        2,
        EnvConfig(observations=("audio", "spectrogram", "intensity")),
        audio=AudioRenderer(),
        autoreset=False,
    )
    obs = env.reset(eps)
    assert obs["audio"].shape == (2, 2, FS)
    assert np.allclose(obs["spectrogram"], spectrogram(obs["audio"]), atol=1e-6)
    assert np.allclose(obs["intensity"], intensity(obs["audio"]))
    obs2, *_ = env.step(np.array([2, 2]))  # turning changes what each ear hears
    assert not np.allclose(obs2["audio"], obs["audio"])


def test_heard_intensity_is_the_intensity_of_what_is_heard_and_cached():
    library = SceneLibrary()
    eps = load_split("val_unheard")[:2]
    audio = AudioRenderer()
    env = BatchedNavEnv(library, eps, 2, EnvConfig(observations=("pose",)), audio=audio, autoreset=False)
    env.reset(eps)
    pose = env.map_pose()
    values = [audio.heard_intensity(e, pose[e, :2], float(pose[e, 2]), 0) for e in range(2)]
    heard = [audio.heard(e, pose[e, :2], float(pose[e, 2]), 0) for e in range(2)]
    assert values == [float(intensity(h)) for h in heard] and values[0] != values[1]
    audio._audio.clear()  # the intensity outlives the audio: a turn back to a pose costs nothing
    audio.heard = None
    assert audio.heard_intensity(0, pose[0, :2], float(pose[0, 2]), 0) == values[0]
    # another sound at the same pose is another value
    audio.set_clip(0, audio.bank.clip(eps[1].sound_id), eps[1].sound_id)
    del audio.heard
    assert audio.heard_intensity(0, pose[0, :2], float(pose[0, 2]), 0) != values[0]


def test_sound_bank_is_deterministic_normalised_and_distinct():
    cat = sounds.catalogue()
    assert len(cat) == 102 and len({s.sound_id for s in cat}) == 102
    clips = np.stack([sounds.synthesise(s.sound_id) for s in cat])
    assert np.array_equal(clips[5], sounds.synthesise(cat[5].sound_id))
    rms = np.sqrt(np.mean(clips.astype(np.float64) ** 2, axis=1))
    peaks = np.abs(clips).max(axis=1)
    limited = peaks >= sounds.PEAK_LIMIT - 1e-6
    assert np.allclose(rms[~limited], sounds.TARGET_RMS, rtol=1e-3)
    assert (rms[limited] < sounds.TARGET_RMS).all()
    assert limited.mean() < 0.25
    spectra = np.abs(np.fft.rfft(clips, axis=1))
    spectra /= np.linalg.norm(spectra, axis=1, keepdims=True)
    similarity = spectra @ spectra.T
    np.fill_diagonal(similarity, 0)
    assert similarity.max() < 0.999  # no two sounds are the same


def test_generated_sources_are_reproducible_normalised_and_varied():
    """Training's generated sounds: one clip per seed, the bank's loudness, and a spread of
    spectra and envelopes that no bank sound (of any split) is among."""
    clips = np.stack([sounds.random_source(np.random.default_rng(seed)) for seed in range(200)])
    assert clips.shape == (200, 16000) and clips.dtype == np.float32 and np.isfinite(clips).all()
    assert np.array_equal(clips[7], sounds.random_source(np.random.default_rng(7)))
    rms = np.sqrt(np.mean(clips.astype(np.float64) ** 2, axis=1))
    peaks = np.abs(clips).max(axis=1)
    limited = peaks >= sounds.PEAK_LIMIT - 1e-6
    assert np.allclose(rms[~limited], sounds.TARGET_RMS, rtol=1e-3) and (rms[limited] < sounds.TARGET_RMS).all()
    assert limited.mean() < 0.5
    power = np.abs(np.fft.rfft(clips, axis=1)) ** 2
    freqs = np.fft.rfftfreq(16000, 1 / 16000)
    centroid = (power * freqs).sum(axis=1) / power.sum(axis=1)
    assert np.percentile(centroid, 90) / np.percentile(centroid, 10) > 3  # dull to bright
    frames = clips.reshape(200, 50, 320).astype(np.float64)
    frame_rms = np.sqrt((frames**2).mean(axis=2))
    modulation = frame_rms.std(axis=1) / frame_rms.mean(axis=1)
    assert (modulation < 0.2).mean() > 0.2 and (modulation > 0.6).mean() > 0.2  # steady and bursty ones
    spectra = np.sqrt(power)
    spectra /= np.linalg.norm(spectra, axis=1, keepdims=True)
    bank = np.stack([sounds.synthesise(s.sound_id) for s in sounds.catalogue()])
    bank_spectra = np.abs(np.fft.rfft(bank, axis=1))
    bank_spectra /= np.linalg.norm(bank_spectra, axis=1, keepdims=True)
    assert (spectra @ bank_spectra.T).max() < 0.99
    similarity = spectra @ spectra.T
    np.fill_diagonal(similarity, 0)
    assert similarity.max() < 0.999


def test_sound_folder_loader(tmp_path):
    rng = np.random.default_rng(0)
    (tmp_path / "sub").mkdir()
    soundfile.write(tmp_path / "a.wav", 0.3 * rng.standard_normal((44100, 2)), 44100)  # stereo, 44.1 kHz
    soundfile.write(tmp_path / "sub" / "b.flac", 0.5 * rng.standard_normal(16000), 8000)  # 2 s at 8 kHz
    soundfile.write(tmp_path / "c.ogg", 0.2 * rng.standard_normal(16000), 16000)
    soundfile.write(tmp_path / "d.oga", 0.2 * rng.standard_normal(16000), 16000, format="OGG")  # freedesktop's
    soundfile.write(tmp_path / "silent.wav", np.zeros(16000), 16000)
    (tmp_path / "broken.wav").write_bytes(b"RIFF....WAVEfmt nonsense")
    (tmp_path / "notes.txt").write_text("not audio")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        clips = sounds.load_sound_folder(tmp_path)
    assert sorted(clips) == ["a", "c", "d", "sub/b"]
    assert len(clips["a"]) == FS and len(clips["sub/b"]) == 2 * FS  # resampled to 16 kHz
    assert all(
        np.sqrt(np.mean(c.astype(np.float64) ** 2)) == pytest.approx(sounds.TARGET_RMS, rel=1e-3)
        for c in clips.values()
    )
    messages = " ".join(str(w.message) for w in caught)
    assert "silent.wav: audio file is silent" in messages and "broken.wav: cannot read audio" in messages


def test_empty_or_missing_sound_folder(tmp_path):
    with pytest.raises(SoundError, match="no usable WAV / FLAC / OGG files"):
        sounds.load_sound_folder(tmp_path)
    with pytest.raises(SoundError, match="sound folder not found"):
        sounds.load_sound_folder(tmp_path / "none")


def write_sofa(path, convention: str = "SimpleFreeFieldHRIR", gain: float = 1.0) -> None:
    """A minimal SOFA file: two measured directions (left, right) with pure-delay HRIRs."""
    ir = np.zeros((2, 2, 64))
    ir[0, 0, 10], ir[0, 1, 14] = gain, 0.5 * gain  # source on the left: left ear first and louder
    ir[1, 0, 14], ir[1, 1, 10] = 0.5 * gain, gain
    with h5py.File(path, "w") as f:
        f.attrs["Conventions"] = "SOFA"
        f.attrs["SOFAConventions"] = convention
        f["Data.IR"] = ir
        f["Data.SamplingRate"] = np.array([16000.0])
        pos = f.create_dataset("SourcePosition", data=np.array([[90.0, 0.0, 1.0], [-90.0, 0.0, 1.0]]))
        pos.attrs["Type"] = "spherical"


def test_measured_hrtf_from_sofa(tmp_path):
    path = tmp_path / "head.sofa"
    write_sofa(path)
    free = Scene("free", (-20, -20, 20, 20), 50.0, np.zeros((0, 6)), np.zeros(0), [])
    model = BRIRModel(free, AcousticConfig(surfaces=False, sofa_path=str(path)))
    left_source = model.brir((0.0, 3.0), (0.0, 0.0), 0.0).data
    assert np.argmax(np.abs(left_source[0])) + 4 == np.argmax(np.abs(left_source[1]))
    assert np.abs(left_source[0]).max() == pytest.approx(2 * np.abs(left_source[1]).max(), rel=0.05)


def test_a_measured_hrtf_is_heard_at_the_diffuse_field_level_whatever_its_files_gain(tmp_path):
    # The reverberant tail is added after the head model: an HRIR set at its own gain would move the
    # direct-to-reverberant ratio, so the set is scaled to a mean energy of 1 over directions and ears.
    room = room_scene()
    brirs = []
    for gain in (1.0, 0.05):
        write_sofa(tmp_path / f"g{gain}.sofa", gain=gain)
        model = BRIRModel(room, AcousticConfig(sofa_path=str(tmp_path / f"g{gain}.sofa")))
        brirs.append(model.brir((1.0, 1.0), (3.0, 2.0), 0.0).data)
    np.testing.assert_allclose(brirs[1], brirs[0], rtol=1e-5, atol=1e-7)
    head = SofaHRTF(tmp_path / "g0.05.sofa", 16000)
    assert np.mean(np.sum(head.ir**2, axis=2)) == pytest.approx(1.0)


def test_sofa_of_the_wrong_convention_is_a_clear_error(tmp_path):
    path = tmp_path / "room.sofa"
    write_sofa(path, "SingleRoomDRIR")
    with pytest.raises(SoundError, match=r"room\.sofa: SOFA convention 'SingleRoomDRIR' is not supported"):
        BRIRModel(room_scene(), AcousticConfig(sofa_path=str(path)))
    (tmp_path / "junk.sofa").write_text("no hdf5 here")
    with pytest.raises(SoundError, match="cannot read SOFA file"):
        BRIRModel(room_scene(), AcousticConfig(sofa_path=str(tmp_path / "junk.sofa")))
