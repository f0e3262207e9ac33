"""The last-metre cues (``avgen_sim.goal_cues``, ``ros2 run avgen_sim goal_cues``): what the
listener hears on the goal node against 1 m and 2 m away, and how well that tells them apart."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from avgen_sim.acoustics import BRIR
from avgen_sim.episodes import load_split
from avgen_sim.goal_cues import CUES, auc, goal_cues
from avgen_sim.sounds import family_of
from avgen_sim.world import SceneLibrary

ROS2 = Path(__file__).resolve().parents[3] / "tools" / "bin" / "ros2"


def test_auc_and_family_names() -> None:
    assert auc([2.0, 3.0], [1.0]) == 1.0 and auc([0.0], [1.0]) == 0.0
    assert auc([1.0, 1.0], [1.0]) == 0.5  # ties count half
    assert auc([1.0, 3.0], [2.0]) == 0.5
    assert family_of("cat_meow_3") == "cat_meow" and family_of("telephone_1") == "telephone"
    assert family_of("alarm-clock-elapsed") == "alarm-clock-elapsed"  # a recording is its own family


def test_direct_to_reverberant_ratio_of_a_known_response() -> None:
    """BRIR.direct_to_reverberant_db: the 1 ms before to 5 ms after the first geometric arrival
    against the rest (the window the localisation probe and goal_cues share)."""
    sr = 16000
    data = np.zeros((2, sr))
    data[:, 100] = 1.0  # the direct sound at its arrival time: energy 2 over both ears
    data[:, 1000:1200] = np.sqrt(1.0 / 200)  # a tail 56 ms later: energy 2 as well
    brir = BRIR(data, sr, SimpleNamespace(times=np.array([100 / sr, 0.02])))
    assert brir.direct_to_reverberant_db() == pytest.approx(0.0, abs=1e-9)
    data[:, 1000:1200] *= np.sqrt(10.0)  # ten times the tail: -10 dB
    assert brir.direct_to_reverberant_db() == pytest.approx(-10.0, abs=1e-9)
    assert brir.direct_to_reverberant_db(window_s=0.1) > 10.0  # a window that takes the tail in too


@pytest.fixture(scope="module")
def cues() -> dict:
    episodes = load_split("val_unheard")[:3]
    return goal_cues(episodes, SceneLibrary(), nodes_per_ring=2), episodes


def test_the_goal_is_louder_than_two_metres_away_and_every_figure_is_a_probability(cues) -> None:
    out, episodes = cues
    assert out["episodes"] == 3 and out["headings"] == 4
    assert set(out["families"]) == {family_of(e.sound_id) for e in episodes}
    for group in (out["overall"], *out["families"].values()):
        assert set(group) == set(CUES)
        for figures in group.values():
            assert set(figures["mean_at_m"]) == {"0", "1", "2"}
            for key in ("auc_goal_vs_1m", "goal_above_1m_same_heading", "goal_above_1m_4_headings"):
                assert 0.0 <= figures[key] <= 1.0, (key, figures)
            assert figures["neighbour_pairs"] > 0
    # what the acoustic map's intensity and the audio's level are for: nearer the source is louder
    for cue in ("intensity", "log_rms", "drr_db"):
        m = out["overall"][cue]["mean_at_m"]
        assert m["0"] > m["2"], (cue, m)
    json.dumps(out)  # the tool prints it as it is


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="nodes_per_ring must be at least 1"):
        goal_cues(load_split("val_unheard")[:1], SceneLibrary(), nodes_per_ring=0)
    r = subprocess.run(
        [str(ROS2), "run", "avgen_sim", "goal_cues", "--episodes", "0"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == ["goal_cues: error: --episodes and --nodes-per-ring must be at least 1"]


def test_the_tool_prints_json(tmp_path: Path) -> None:
    r = subprocess.run(
        [str(ROS2), "run", "avgen_sim", "goal_cues", "--episodes", "1", "--nodes-per-ring", "1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["episodes"] == 1 and out["split"] == "val_unheard" and set(out["overall"]) == set(CUES)
