"""The localisation probe (avgen_policy.localisation): what it renders, the inputs it feeds the
audio encoder, and its report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from avgen_policy import localisation, networks
from avgen_policy.tools import localisation_probe


@pytest.fixture(scope="module")
def samples():
    return localisation.render_samples("train", "train", 24, seed=0, listeners_per_source=4)


def test_samples_hold_the_agents_spectrogram_and_the_interaural_coherence(samples) -> None:
    assert samples.features.shape == (24, 65, 26, 2) and samples.phase.shape == (24, 65, 26, 2)
    assert np.all(np.abs(samples.bearing) <= np.pi) and samples.line_of_sight.dtype == bool
    assert np.all(np.abs(samples.phase) <= 1.0 + 1e-5)  # a coherence: Cauchy-Schwarz bounds it
    assert samples.inputs("magnitude").shape == (24, 2, 65, 26)
    assert samples.inputs("phase").shape == (24, 2, 65, 26)
    both = samples.inputs("magnitude+phase")
    assert both.shape == (24, 4, 65, 26)
    assert np.array_equal(both[:, :2].numpy(), samples.inputs("magnitude").numpy())
    # log_magnitude is what an agent with model.spectrogram_log feeds its encoder
    logs = samples.inputs("log_magnitude")
    expected = np.log(np.expm1(samples.features.astype(np.float64)) + networks.LOG_FLOOR) - networks.LOG_CENTRE
    assert np.allclose(logs.numpy(), np.moveaxis(expected / networks.LOG_SPREAD, -1, 1), atol=1e-4)
    with pytest.raises(ValueError, match="features must be one of"):
        samples.inputs("ild")


def test_a_probe_on_each_input_reports_errors_beside_chance(samples) -> None:
    for features in localisation.FEATURES:
        net = localisation.train_bearing(samples, epochs=1, seed=0, hidden=16, features=features)
        predicted = localisation.predict(net, samples, features)
        assert predicted.shape == (24,) and np.all(np.abs(predicted) <= np.pi)
        report = localisation.summarise(predicted, samples, seed=0)
        assert 0 <= report["median_error_deg"] <= 180 and 0 <= report["within_45_deg"] <= 1
        assert 0 <= report["chance_median_error_deg"] <= 180


def test_the_tool_refuses_bad_arguments_clearly(capsys) -> None:
    assert localisation_probe.main(["--train", "0"]) == 1
    assert "--train, --val and --epochs must be at least 1" in capsys.readouterr().err
    assert localisation_probe.main(["--head", "/nowhere/head.sofa"]) == 1
    assert "no such SOFA file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        localisation_probe.main(["--features", "ild"])


def test_the_tool_prints_one_result_per_head_and_input(capsys) -> None:
    argv = ["--train", "16", "--val", "8", "--epochs", "1", "--features", "magnitude", "--features", "phase"]
    assert localisation_probe.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert [(r["head"], r["features"]) for r in out["heads"]] == [("spherical", "magnitude"), ("spherical", "phase")]
    assert out["val"]["observations"] == 8
