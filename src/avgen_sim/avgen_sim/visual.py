"""Geometry for the visualisation topics (ROS-free): the scene's floor plan as an occupancy grid
placed in the episode's odom frame, so RViz / Foxglove can show it under the live maps."""

from __future__ import annotations

import numpy as np

from avgen_sim.geometry import Raster, rasterize
from avgen_sim.scene import Scene


def scene_grid_in_odom(
    scene: Scene, start_pose: np.ndarray, resolution: float = 0.05, band: tuple[float, float] = (0.2, 1.5)
) -> tuple[np.ndarray, float, np.ndarray, float]:
    """(int8 values 0 / 100, resolution, origin (x, y) in odom, origin yaw in odom): the grid is
    built in the map frame and its origin pose expressed in odom (no resampling)."""
    raster = Raster.covering(scene.bounds, resolution)
    values = np.where(rasterize(scene.blocking_boxes(band), raster), 100, 0).astype(np.int8)
    origin = points_in_odom(np.asarray(raster.origin[:2], dtype=np.float64)[None], start_pose)[0]
    return values, resolution, origin, -float(start_pose[2])


def points_in_odom(points: np.ndarray, start_pose: np.ndarray) -> np.ndarray:
    """(N, 2) map-frame points in the episode's odom frame, whose origin is the start pose
    (x, y, yaw) of the agent in the map (REP-105: odom starts where the robot starts)."""
    x0, y0, yaw0 = (float(v) for v in start_pose)
    c, s = np.cos(yaw0), np.sin(yaw0)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    dx, dy = p[:, 0] - x0, p[:, 1] - y0
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])
