"""model.spectrogram_log: the audio encoder's input as log magnitudes, computed inside the network
from the unchanged observation, so the environments, nodes, bags and older checkpoints are as before."""

from __future__ import annotations

import numpy as np
import torch

from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import ModelConfig, load_config
from avgen_policy.networks import LOG_CENTRE, LOG_FLOOR, LOG_SPREAD, prepare_spectrogram


def _observation(magnitudes: np.ndarray) -> torch.Tensor:
    """(B, F, T, 2) observation of pooled |STFT| values, as avgen_sim.features.spectrogram makes it."""
    return torch.from_numpy(np.log1p(magnitudes).astype(np.float32))


def test_the_default_input_is_the_scaled_observation():
    obs = _observation(np.random.default_rng(0).uniform(0, 2, (3, 65, 26, 2)))
    cfg = ModelConfig()
    assert cfg.spectrogram_log is False and load_config("av_gen", "cpu").model.spectrogram_log is False
    assert torch.equal(prepare_spectrogram(obs, cfg), obs.permute(0, 3, 1, 2) * cfg.spectrogram_scale)


def test_log_input_keeps_the_interaural_level_difference_of_a_quiet_source():
    """A source 100 times quieter: with log1p (the default) the left-right difference of a bin
    shrinks about 100 times; with log magnitudes it stays, and only the level moves."""
    rng = np.random.default_rng(1)
    left = rng.uniform(0.01, 1.0, (1, 65, 26))
    mags = np.stack([left, 0.5 * left], axis=-1)  # the right ear 6 dB down in every bin
    cfg_log = ModelConfig(spectrogram_log=True)
    loud, quiet = (prepare_spectrogram(_observation(k * mags), cfg_log).double() for k in (1.0, 0.01))
    ild_loud, ild_quiet = loud[:, 0] - loud[:, 1], quiet[:, 0] - quiet[:, 1]
    expected = np.log((left + LOG_FLOOR) / (0.5 * left + LOG_FLOOR)) / LOG_SPREAD
    assert np.allclose(ild_loud.numpy(), expected, atol=1e-4)
    quiet_expected = np.log((0.01 * left + LOG_FLOOR) / (0.005 * left + LOG_FLOOR)) / LOG_SPREAD
    assert np.allclose(ild_quiet.numpy(), quiet_expected, atol=1e-3)
    assert float(ild_quiet.mean()) > 0.8 * float(ild_loud.mean())  # the cue survives the 40 dB drop
    lin = ModelConfig()
    d_loud, d_quiet = (prepare_spectrogram(_observation(k * mags), lin).double() for k in (1.0, 0.01))
    ratio = float((d_quiet[:, 0] - d_quiet[:, 1]).mean() / (d_loud[:, 0] - d_loud[:, 1]).mean())
    assert ratio < 0.03  # the default input: the cue shrinks with the level
    # silence and the largest magnitudes stay finite, near unit scale
    edge = prepare_spectrogram(_observation(np.array([0.0, 50.0]).reshape(1, 1, 1, 2)), cfg_log)
    assert torch.isfinite(edge).all() and float(edge.abs().max()) < 4.0
    assert abs(float(edge[0, 0, 0, 0]) - (np.log(LOG_FLOOR) - LOG_CENTRE) / LOG_SPREAD) < 1e-6  # silence: the floor


def test_a_policy_with_log_input_round_trips_and_encodes_log_magnitudes(tmp_path):
    cfg = load_config("av_wan", "cpu", {"model": {"spectrogram_log": True, "hidden": 32}})
    policy = build_policy(cfg)
    path = checkpoint.save(tmp_path / "log.pt", checkpoint.model_payload(policy, cfg))
    loaded, loaded_cfg, _ = checkpoint.load_policy(path)
    assert loaded_cfg.model.spectrogram_log is True
    m = cfg.model
    spec = _observation(np.random.default_rng(2).uniform(0, 1, (2, *m.spectrogram_shape, 2)))
    obs = {
        "spectrogram": spec,
        "occupancy": torch.zeros(2, 2, m.map_size, m.map_size),
        "acoustic": torch.zeros(2, m.acoustic_crop, m.acoustic_crop),
    }
    with torch.no_grad():
        _, audio = loaded.encode(obs)  # the policy's own path from the observation
        assert torch.allclose(audio, loaded.audio(prepare_spectrogram(spec, loaded_cfg.model)))
        default_input = loaded.audio(prepare_spectrogram(spec, ModelConfig(hidden=32)))
    assert torch.isfinite(audio).all() and not torch.allclose(audio, default_input)


def test_the_shipped_models_keep_the_input_each_member_was_trained_on():
    """Checkpoints older than the key load with it off; in an ensemble each member keeps its own
    (the shipped av_wan's third member was trained on log magnitudes), so every member acts on
    the input it learned from."""
    expected = {"av_nav": [False], "av_wan": [False, False, True, False, False], "av_gen": [False] * 5}
    for name, flags in expected.items():
        policy, config, data = checkpoint.load_policy(name)
        configs = checkpoint.member_configs(data, name) if checkpoint.is_ensemble(data) else [config]
        assert [c.model.spectrogram_log for c in configs] == flags, name
        if checkpoint.is_ensemble(data):
            assert [m.config.spectrogram_log for m in policy.members] == flags, name
