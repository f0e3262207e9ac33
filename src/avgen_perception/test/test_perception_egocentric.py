"""The one egocentric-crop convention (avgen_perception.egocentric) and the two maps that use it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from avgen_perception.acoustic_map import AcousticMap, AcousticMapConfig
from avgen_perception.egocentric import egocentric_crop
from avgen_perception.occupancy import OccupancyConfig, OccupancyMap

DATA = Path(__file__).resolve().parent / "data" / "egocentric_crops.npz"

# A 5 x 5 grid of 1 m cells centred on the odom origin; cell [row, col] (row = y, col = x) holds
# 10 * row + col, so the cell at odom (x, y) holds 10 * (y + 2) + (x + 2).
GRID = (10 * np.arange(5)[:, None] + np.arange(5)[None, :]).astype(np.float32)
ORIGIN = (-2.5, -2.5)


@pytest.mark.parametrize(
    ("pose", "expected"),
    [
        # facing +x: row 0 is x = +1 (ahead), column 0 is y = +1 (left)
        ((0.0, 0.0, 0.0), [[33, 23, 13], [32, 22, 12], [31, 21, 11]]),
        # facing +y: row 0 is y = +1, column 0 is x = -1
        ((0.0, 0.0, 0.5 * np.pi), [[31, 32, 33], [21, 22, 23], [11, 12, 13]]),
        # at (1, 0) facing -x: row 0 is x = 0, column 0 is y = -1
        ((1.0, 0.0, np.pi), [[12, 22, 32], [13, 23, 33], [14, 24, 34]]),
        # facing -y, a little off the cell centre: the same cells as on it
        ((0.2, -0.3, -0.5 * np.pi), [[13, 12, 11], [23, 22, 21], [33, 32, 31]]),
        # at (2, 0) facing +x: the row ahead lies off the map and reads the fill value
        ((2.0, 0.0, 0.0), [[-1, -1, -1], [34, 24, 14], [33, 23, 13]]),
    ],
)
def test_crop_by_hand(pose, expected):
    crop = egocentric_crop(GRID, ORIGIN, 1.0, pose, 3, fill=-1.0)
    assert crop.dtype == np.float32
    assert crop.tolist() == expected


def test_even_crop_puts_the_agent_behind_and_right_of_the_centre():
    crop = egocentric_crop(GRID, ORIGIN, 1.0, (0.0, 0.0, 0.0), 2)
    assert crop.tolist() == [[33, 23], [32, 22]]  # the agent's own cell (22) is [1, 1]


def test_leading_channels_are_cropped_alike():
    both = egocentric_crop(np.stack([GRID, -GRID]), ORIGIN, 1.0, (0.0, 0.0, 0.5 * np.pi), 3)
    assert both.shape == (2, 3, 3)
    assert np.array_equal(both[1], -both[0])
    assert both[0].tolist() == [[31, 32, 33], [21, 22, 23], [11, 12, 13]]


def test_both_maps_use_the_convention():
    occ = OccupancyMap(OccupancyConfig(global_cells=5, cell_size=1.0))
    occ.grid[0] = GRID / 100.0
    occ.grid[1] = 1.0
    crop = occ.egocentric_crop((0.0, 0.0, 0.5 * np.pi), 3)
    assert np.array_equal(crop[0], np.float32([[31, 32, 33], [21, 22, 23], [11, 12, 13]]) / 100.0)
    assert crop[1].min() == 1.0
    amap = AcousticMap(AcousticMapConfig(resolution=1.0, size=5, crop=3))
    amap.values[:] = GRID
    amap.values[4, 3] = np.nan  # not visited: (x, y) = (1, 2)
    assert amap.egocentric_crop(np.array([0.0, 0.0, 0.5 * np.pi])).tolist() == [
        [31, 32, 33],
        [21, 22, 23],
        [11, 12, 13],
    ]
    assert amap.egocentric_crop(np.array([0.0, 1.0, 0.5 * np.pi])).tolist() == [
        [41, 42, 0],
        [31, 32, 33],
        [21, 22, 23],
    ]


def test_crops_are_those_of_the_maps_own_code_before_it_was_shared():
    """Seeded maps and poses (continuous, off the map, on cell centres at quarter turns) and the
    crops that OccupancyMap and AcousticMap made with their own crop code: the same bytes."""
    ref = np.load(DATA)
    occ = OccupancyMap(OccupancyConfig(global_cells=21, cell_size=0.1))
    occ.grid[:] = ref["occupancy"]
    for size in (9, 8):
        got = np.stack([occ.egocentric_crop(tuple(p), size) for p in ref["occupancy_poses"]])
        assert got.dtype == np.float32 and got.tobytes() == ref[f"occupancy_crops_{size}"].tobytes()
    amap = AcousticMap(AcousticMapConfig(resolution=0.5, size=11))
    amap.values[:] = ref["acoustic"]
    got = np.stack([amap.egocentric_crop(p, 7) for p in ref["acoustic_poses"]])
    assert got.dtype == np.float32 and got.tobytes() == ref["acoustic_crops"].tobytes()
