"""Scenes: procedural homes are deterministic and home-like; scene files reload exactly."""

from __future__ import annotations

import json

import numpy as np
import pytest

from avgen_sim.errors import SceneError
from avgen_sim.homes import generate_home
from avgen_sim.navgraph import NavGraphConfig
from avgen_sim.scene import CLUTTER, FIXTURE, FURNITURE, WALL, Scene

BAND = NavGraphConfig().obstacle_band


def test_same_seed_same_home_other_seed_other_home():
    a, b, c = generate_home(7), generate_home(7), generate_home(8)
    assert a.checksum() == b.checksum()
    assert np.array_equal(a.boxes, b.boxes)
    assert a.checksum() != c.checksum()


@pytest.mark.parametrize("seed", [0, 11, 23, 42])
def test_home_has_rooms_doors_and_furniture_of_every_height(seed: int):
    scene = generate_home(seed)
    assert len(scene.rooms) >= 4
    assert len(scene.doors) >= len(scene.rooms) - 1  # a tree of doors at least
    assert 2.4 <= scene.ceiling_height <= 3.0
    walls = scene.boxes[scene.kinds == WALL]
    assert np.allclose(walls[:, 4], 0.0) and np.allclose(walls[:, 5], scene.ceiling_height)
    furniture = scene.boxes[scene.kinds == FURNITURE]
    below = scene.boxes[scene.kinds == CLUTTER]
    above = scene.boxes[scene.kinds == FIXTURE]
    assert len(furniture) > 10
    assert (furniture[:, 5] > BAND[0]).all() and (furniture[:, 4] < BAND[1]).all()  # inside the band
    assert len(below) and (below[:, 5] < BAND[0]).all()  # rugs, toys: below the obstacle band
    assert len(above) and (above[:, 4] > BAND[1]).all()  # wall cabinets, lamps: above it
    # Some furniture has free space underneath (table tops on legs).
    assert ((furniture[:, 4] > 0.3) & (furniture[:, 5] < 1.0)).any()
    # Every piece of furniture stands inside a room, none inside a wall.
    for box in scene.boxes[scene.kinds != WALL]:
        cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        assert scene.room_at(cx, cy) is not None


def test_room_sizes_vary_and_walls_enclose_the_home():
    scene = generate_home(5)
    areas = np.array([r.area for r in scene.rooms])
    assert areas.max() > 2 * areas.min()
    xmin, ymin, xmax, ymax = scene.bounds
    walls = scene.boxes[scene.kinds == WALL]
    assert np.isclose(walls[:, 0].min(), xmin) and np.isclose(walls[:, 2].max(), xmax)
    assert np.isclose(walls[:, 1].min(), ymin) and np.isclose(walls[:, 3].max(), ymax)


def test_scene_file_round_trip_is_exact(tmp_path):
    scene = generate_home(3)
    path = scene.save(tmp_path / "home.json")
    back = Scene.load(path)
    assert back.checksum() == scene.checksum()
    assert np.array_equal(back.boxes, scene.boxes) and np.array_equal(back.kinds, scene.kinds)
    assert back.rooms == scene.rooms and back.doors == scene.doors and back.labels == scene.labels


def test_scene_file_with_unknown_version_names_file_and_version(tmp_path):
    data = generate_home(1).to_dict()
    data["version"] = 99
    path = tmp_path / "future.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SceneError, match=r"future\.json: scene file version 99 is not supported"):
        Scene.load(path)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{not json", "not valid JSON"),
        ('{"format": "something-else"}', "not an avgen-scene file"),
        ('{"format": "avgen-scene", "version": 1}', "malformed scene file"),
    ],
)
def test_bad_scene_files_give_clear_errors(tmp_path, content: str, message: str):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(SceneError, match=message) as info:
        Scene.load(path)
    assert str(path) in str(info.value)


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="cannot read scene file"):
        Scene.load(tmp_path / "nope.json")


def test_degenerate_box_is_rejected():
    with pytest.raises(SceneError, match="zero or negative size"):
        Scene("x", (0, 0, 1, 1), 2.5, np.array([[0, 0, 0, 1, 0, 1]]), np.array([WALL]), ["wall"])
