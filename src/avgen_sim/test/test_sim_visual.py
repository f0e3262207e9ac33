"""The visualisation geometry (``avgen_sim.visual``): map-frame points and the floor plan placed in
the episode's odom frame, whose origin is the agent's start pose (REP-105)."""

from __future__ import annotations

import numpy as np

from avgen_sim.geometry import Raster
from avgen_sim.visual import points_in_odom, scene_grid_in_odom
from avgen_sim.world import SceneLibrary


def test_points_in_odom_of_a_turned_start() -> None:
    start = np.array([1.0, 2.0, np.pi / 2])  # at (1, 2), facing map +y
    out = points_in_odom(np.array([[1.0, 2.0], [1.0, 3.0], [0.0, 2.0]]), start)
    # the start is the origin; 1 m ahead (map +y) is odom +x; 1 m to the left (map -x) is odom +y
    np.testing.assert_allclose(out, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], atol=1e-12)
    assert points_in_odom(np.array([3.0, 2.0]), start).shape == (1, 2)  # one point
    assert points_in_odom(np.zeros((0, 2)), start).shape == (0, 2)  # none: an empty trajectory


def test_the_floor_plan_is_placed_at_the_start_pose() -> None:
    scene = SceneLibrary().get("home-v1-00046").scene
    start = np.array([4.0, 3.0, -np.pi / 2])
    values, resolution, origin, yaw = scene_grid_in_odom(scene, start)
    assert set(np.unique(values)) <= {0, 100} and 100 in values and resolution == 0.05
    raster = Raster.covering(scene.bounds, resolution)
    np.testing.assert_allclose(origin, points_in_odom(np.asarray(raster.origin[:2]), start)[0])
    assert yaw == np.pi / 2  # the map frame turned back by the start heading
