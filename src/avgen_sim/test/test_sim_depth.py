"""Depth rendering: exact against hand geometry, pinhole model, furniture heights, REP-118."""

from __future__ import annotations

import numpy as np
import pytest

from avgen_sim.depth import DepthCamera, DepthRenderer
from avgen_sim.homes import generate_home
from avgen_sim.scene import FURNITURE, WALL, Scene

CAM = DepthCamera()
CEIL = 2.5


def room(extra: list[tuple] = ()) -> Scene:
    """A wall 3 m ahead (x = 3), a side wall 1.5 m to the left (y = 1.5), open elsewhere."""
    boxes = [(3.0, -20, 3.2, 20, 0, CEIL), (-20, 1.5, 2.9, 1.7, 0, CEIL), *extra]
    kinds = [WALL, WALL] + [FURNITURE] * len(extra)
    return Scene("test", (-20, -20, 20, 20), CEIL, np.array(boxes), np.array(kinds), ["b"] * len(boxes))


def rays():
    f = CAM.focal
    u = np.arange(CAM.width)
    v = np.arange(CAM.height)
    return -(u - CAM.cx) / f, (v - CAM.cy) / f  # left per unit depth, down per unit depth


def test_camera_intrinsics_match_hfov_90():
    assert CAM.focal == pytest.approx(64.0)
    assert (CAM.cx, CAM.cy) == (63.5, 63.5)


def test_wall_at_known_distance_is_exact_at_the_centre():
    depth = DepthRenderer(room(), CAM).render(0.0, 0.0, 0.0)
    centre = depth[62:66, 62:66]
    assert np.abs(centre - 3.0).max() < 0.01
    assert depth.dtype == np.float32 and depth.shape == (128, 128)


def test_pinhole_model_off_centre():
    depth = DepthRenderer(room(), CAM).render(0.0, 0.0, 0.0)
    tan_left, k = rays()
    h = CAM.sensor_height
    for v in range(0, 128, 9):
        for u in range(0, 128, 9):
            candidates = [3.0]  # front wall: planar, depth = distance everywhere on it
            if tan_left[u] > 0:
                candidates.append(1.5 / tan_left[u])  # side wall at y = 1.5 meets the ray at z = 1.5 / tan
            if k[v] > 0:
                candidates.append(h / k[v])  # floor
            elif k[v] < 0:
                candidates.append((h - CEIL) / k[v])  # ceiling
            assert depth[v, u] == pytest.approx(min(candidates), abs=1e-4), (u, v)


def test_rotated_pose_sees_the_same_wall():
    r = DepthRenderer(room(), CAM)
    # Standing at (1, -2) looking north (+y) at yaw 90 deg: the side wall (y = 1.5) is 3.5 m ahead.
    depth = r.render(1.0, -2.0, np.pi / 2)
    assert depth[63:65, 63:65] == pytest.approx(3.5, abs=1e-4)


def test_low_box_table_and_hanging_box():
    low = (1.5, -0.3, 1.8, 0.3, 0.0, 0.15)  # below the optical axis only
    table = (1.0, 0.6, 1.6, 1.2, 0.70, 0.74)  # a table top with free space under it (no legs)
    hanging = (2.0, -1.2, 2.3, -0.6, 2.0, 2.3)  # above the camera
    r = DepthRenderer(room([low, table, hanging]), CAM)
    depth = r.render(0.0, 0.0, 0.0)
    tan_left, k = rays()
    h = CAM.sensor_height
    # Centre column, rows: the low box's front face at x = 1.5 between heights 0 and 0.15.
    col = 64
    for v in range(128):
        z_face = 1.5  # optical depth of the face for the centre column (x forward)
        height = h - z_face * k[v]
        expected_floor = h / k[v] if k[v] > 0 else np.inf
        if 0.0 <= height <= 0.15:
            assert depth[v, col] == pytest.approx(1.5, abs=1e-4)
        elif k[v] > 0 and expected_floor < 1.5:
            assert depth[v, col] == pytest.approx(expected_floor, abs=1e-4)
    # The optical axis passes over the low box and under the hanging one: it sees the wall.
    assert depth[63, 63] == pytest.approx(3.0, abs=1e-4)
    # A ray below the table top but above the floor passes under the table.
    u = int(np.argmin(np.abs(tan_left - 0.9 / 1.3)))  # column aimed at the table's middle
    v_under = int(np.argmin(np.abs(k - (h - 0.3) / 1.3)))  # reaches 0.3 m height at the table
    z_enter = 1.0  # the table's near edge (x = 1.0) is 1 m of optical depth away
    assert depth[v_under, u] == pytest.approx(h / k[v_under], abs=1e-3)  # the floor behind the table
    assert depth[v_under, u] > z_enter + 0.5
    # A ray that hits the table top from above: depth = (h - 0.74) / k.
    v_top = int(np.argmin(np.abs(k - (h - 0.74) / 1.3)))
    assert depth[v_top, u] == pytest.approx((h - 0.74) / k[v_top], abs=1e-3)
    # Hanging box: upward rays toward (2.15, -0.9) at height ~2.15 hit its front face at x = 2.0.
    u_h = int(np.argmin(np.abs(tan_left + 0.9 / 2.0)))
    v_h = int(np.argmin(np.abs(k + (2.15 - h) / 2.0)))
    assert depth[v_h, u_h] == pytest.approx(2.0, abs=1e-3)


def test_beyond_max_range_is_positive_infinity():
    far = Scene("far", (-30, -30, 30, 30), 50.0, np.array([(12.0, -30, 12.2, 30, 0, 50.0)]), np.array([WALL]), ["wall"])
    depth = DepthRenderer(far, CAM).render(0.0, 0.0, 0.0)
    assert np.isposinf(depth[63, 63])  # the wall is 12 m away, the camera sees 10 m
    assert np.isfinite(depth[-1, 64])  # the floor close by is seen
    assert not np.isnan(depth).any()


def test_min_range_gives_negative_infinity():
    cam = DepthCamera(min_range=0.5)
    close = room([(0.3, -0.2, 0.4, 0.2, 0.0, 2.0)])
    depth = DepthRenderer(close, cam).render(0.0, 0.0, 0.0)
    assert np.isneginf(depth[63, 63])


def test_generated_home_renders_finite_or_inf_never_nan():
    scene = generate_home(2)
    r = DepthRenderer(scene, CAM)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform(scene.bounds[0] + 0.5, scene.bounds[2] - 0.5)
        y = rng.uniform(scene.bounds[1] + 0.5, scene.bounds[3] - 0.5)
        depth = r.render(x, y, rng.uniform(-np.pi, np.pi))
        assert not np.isnan(depth).any()
        assert (depth[np.isfinite(depth)] >= 0).all()
