"""Acoustic map: visited cells hold the intensities heard there; odom frame; egocentric crop."""

from __future__ import annotations

import numpy as np
import pytest

from avgen_perception.acoustic_map import AcousticMap, AcousticMapConfig
from avgen_sim.audio import AudioRenderer
from avgen_sim.env import BatchedNavEnv, EnvConfig
from avgen_sim.episodes import load_split
from avgen_sim.features import intensity
from avgen_sim.world import SceneLibrary


def test_first_visit_writes_later_visits_average():
    amap = AcousticMap()
    amap.write(2.0, -1.0, 4.0)
    assert amap.values[amap.cell_of(2.0, -1.0)] == 4.0
    amap.write(2.2, -0.9, 2.0)  # same cell (continuous pose near the node)
    assert amap.values[amap.cell_of(2.0, -1.0)] == 3.0
    amap.write(2.0, -1.0, 1.0)
    assert amap.values[amap.cell_of(2.0, -1.0)] == 2.0
    assert np.isnan(amap.values).sum() == amap.values.size - 1
    assert not amap.write(1e4, 0.0, 1.0)  # outside the map: ignored, reported
    with pytest.raises(ValueError, match="finite"):
        amap.write(0.0, 0.0, float("nan"))


def test_map_values_at_visited_cells_equal_the_intensities_heard():
    library = SceneLibrary()
    ep = load_split("val_unheard")[7]
    env = BatchedNavEnv(
        library, [ep], 1, EnvConfig(observations=("pose", "audio")), audio=AudioRenderer(), autoreset=False
    )
    obs = env.reset()
    amap = AcousticMap()
    heard: dict[tuple[int, int], list[float]] = {}
    rng = np.random.default_rng(0)
    for _ in range(60):
        value = amap.update(obs["audio"][0], obs["pose"][0])
        assert value == pytest.approx(float(intensity(obs["audio"][0])))
        heard.setdefault(amap.cell_of(*obs["pose"][0][:2]), []).append(value)
        obs, *_ = env.step(np.array([rng.choice([1, 1, 2, 3])]))
    assert len(heard) >= 3
    for cell, values in heard.items():
        expected = values[0]
        for v in values[1:]:
            expected = 0.5 * expected + 0.5 * v
        assert amap.values[cell] == pytest.approx(expected, rel=1e-6)
    assert int(np.isfinite(amap.values).sum()) == len(heard)


def test_egocentric_crop_rotates_with_the_agent():
    amap = AcousticMap(AcousticMapConfig(size=21))
    amap.write(3.0, 0.0, 7.0)  # 3 m along +x of odom
    ahead = amap.egocentric_crop(np.array([0.0, 0.0, 0.0]))
    assert ahead.shape == (20, 20)
    assert ahead[10 - 3, 10] == 7.0  # facing +x: 3 cells ahead
    left = amap.egocentric_crop(np.array([0.0, 0.0, -np.pi / 2]))  # facing -y: +x is on the left
    assert left[10, 10 - 3] == 7.0
    assert np.count_nonzero(left) == 1
