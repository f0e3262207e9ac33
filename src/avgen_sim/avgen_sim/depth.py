"""Egocentric depth images rendered analytically from a scene's boxes.

Pinhole camera, ``width x height`` pixels, horizontal field of view ``hfov``, optical axis level
at ``sensor_height`` above the floor. Pixel values are REP-118 depth: the z coordinate in the
camera optical frame [m] (distance along the optical axis, not along the ray), float32;
``+inf`` where the nearest surface is beyond ``max_range`` (no return), ``-inf`` where it is
closer than ``min_range``, NaN never (every ray meets floor, ceiling or a box).

Why it is exact and fast: every surface of a 2.5-D box world is vertical (box sides) or
horizontal (floor, ceiling, box tops and bottoms). For image column u the 2-D ray in the floor
plan, scaled by ``L_u = sqrt(1 + ((u - cx) / f)^2)``, turns horizontal distance into optical
depth; along it height changes linearly with depth. So a column needs one slab test per box
(NumPy over all columns at once), the first full-height hit (a wall) hides everything behind it,
and the few lower boxes in front are resolved per pixel in closed form (front face, top, or
bottom). Floor and ceiling depths depend on the row only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avgen_sim import kernels
from avgen_sim.geometry import ray_box_intervals, slab
from avgen_sim.scene import Scene


@dataclass(frozen=True)
class DepthCamera:
    width: int = 128  # pixels
    height: int = 128  # pixels
    hfov_deg: float = 90.0  # horizontal field of view [degrees]
    sensor_height: float = 1.25  # camera height above the floor [m]
    max_range: float = 10.0  # [m]: farther surfaces read +Inf (REP-118)
    min_range: float = 0.0  # [m]: nearer surfaces read -Inf (REP-118)

    @property
    def focal(self) -> float:
        return 0.5 * self.width / np.tan(np.deg2rad(self.hfov_deg) / 2)

    @property
    def cx(self) -> float:
        """Principal point, ROS CameraInfo convention (pixel centres at integers)."""
        return 0.5 * (self.width - 1)

    @property
    def cy(self) -> float:
        return 0.5 * (self.height - 1)

    def intrinsics(self) -> np.ndarray:
        f = self.focal
        return np.array([[f, 0.0, self.cx], [0.0, f, self.cy], [0.0, 0.0, 1.0]])


class DepthRenderer:
    """Renders depth images of one scene; pure per pose (cache the results freely)."""

    def __init__(self, scene: Scene, camera: DepthCamera | None = None) -> None:
        self.scene = scene
        self.camera = cam = camera or DepthCamera()
        f = cam.focal
        u = np.arange(cam.width, dtype=np.float64)
        v = np.arange(cam.height, dtype=np.float64)
        self._tan_u = -(u - cam.cx) / f  # leftward offset per unit depth (column u is to the right for u > cx)
        self._L = np.sqrt(1.0 + self._tan_u**2)  # horizontal distance per unit optical depth
        self._k = (v - cam.cy) / f  # downward slope per unit optical depth (row v below the centre for v > cy)
        h, ceiling = cam.sensor_height, scene.ceiling_height
        with np.errstate(divide="ignore"):
            self._plane_depth = np.where(
                self._k > 0, h / self._k, np.where(self._k < 0, (h - ceiling) / self._k, np.inf)
            )
        boxes = scene.boxes
        full = (boxes[:, 4] <= 0.0) & (boxes[:, 5] >= ceiling)
        self._walls = boxes[full]
        self._others = boxes[~full]
        # Horizontal reach of the frustum: the corner rays travel L_max times the max depth.
        self._reach = cam.max_range * float(self._L.max())

    def _nearby(self, boxes: np.ndarray, x: float, y: float) -> np.ndarray:
        if len(boxes) == 0:
            return boxes
        dx = np.maximum(np.maximum(boxes[:, 0] - x, x - boxes[:, 2]), 0.0)
        dy = np.maximum(np.maximum(boxes[:, 1] - y, y - boxes[:, 3]), 0.0)
        return boxes[dx * dx + dy * dy <= self._reach**2]

    def render(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Depth image (height, width) float32 at camera position (x, y) looking along ``yaw``."""
        if kernels.compiled():
            cam = self.camera
            out = np.empty((cam.height, cam.width), dtype=np.float32)
            _render_kernel(
                float(x), float(y), np.cos(yaw), np.sin(yaw), self._tan_u, self._L, self._k, cam.cy, cam.focal,
                self._plane_depth, self._walls, self._others, self._reach, cam.sensor_height, cam.max_range,
                cam.min_range, out,
            )  # fmt: skip
            return out
        return self.render_reference(x, y, yaw)

    def render_reference(self, x: float, y: float, yaw: float) -> np.ndarray:
        """:meth:`render` in NumPy (the reference path)."""
        cam = self.camera
        c, s = np.cos(yaw), np.sin(yaw)
        # column ray direction (unnormalised: forward + tan_u * left), per unit optical depth
        dirs = np.stack([c - s * self._tan_u, s + c * self._tan_u], axis=1) / self._L[:, None]
        origin = np.array([x, y])

        depth_wall = np.full(cam.width, np.inf)
        walls = self._nearby(self._walls, x, y)
        if len(walls):
            t0, t1 = ray_box_intervals(origin, dirs, walls)
            hit = t1 >= np.maximum(t0, 0.0)
            s_hit = np.where(hit, np.maximum(t0, 0.0), np.inf).min(axis=1)
            depth_wall = s_hit / self._L

        image = np.minimum(self._plane_depth[:, None], depth_wall[None, :])

        others = self._nearby(self._others, x, y)
        if len(others):
            t0, t1 = ray_box_intervals(origin, dirs, others)
            s0 = np.maximum(t0, 0.0)
            hit = (t1 >= s0) & (s0 / self._L[:, None] < depth_wall[:, None])
            cols, ks = np.nonzero(hit)
            if len(cols):
                z_in = s0[cols, ks] / self._L[cols]  # optical depth where the ray enters the footprint
                z_out = t1[cols, ks] / self._L[cols]
                z0 = others[ks, 4][:, None]
                z1 = others[ks, 5][:, None]
                k = self._k[None, :]
                h = cam.sensor_height
                height_in = h - z_in[:, None] * k  # ray height entering the footprint, per row
                front = (height_in >= z0) & (height_in <= z1)
                with np.errstate(divide="ignore", invalid="ignore"):
                    z_top = (h - z1) / k  # ray meets the top plane (descending rays)
                    z_bot = (h - z0) / k  # ray meets the bottom plane (ascending rays)
                top = (height_in > z1) & (k > 0) & (z_top <= z_out[:, None])
                bottom = (height_in < z0) & (k < 0) & (z_bot <= z_out[:, None])
                hit_depth = np.where(front, z_in[:, None], np.where(top, z_top, np.where(bottom, z_bot, np.inf)))
                per_column = np.full((cam.width, cam.height), np.inf)
                np.minimum.at(per_column, cols, hit_depth)
                image = np.minimum(image, per_column.T)

        out = image.astype(np.float32)
        out[out > cam.max_range] = np.inf
        if cam.min_range > 0:
            out[out < cam.min_range] = -np.inf
        return out


@kernels.helper
def _near(boxes, b: int, x: float, y: float, reach: float) -> bool:
    """Whether box ``b``'s footprint is within ``reach`` of (x, y) (DepthRenderer._nearby's test)."""
    dx = max(max(boxes[b, 0] - x, x - boxes[b, 2]), 0.0)
    dy = max(max(boxes[b, 1] - y, y - boxes[b, 3]), 0.0)
    return dx * dx + dy * dy <= reach * reach


@kernels.jit
def _render_kernel(x, y, c, s, tan_u, L, k, cy, f, plane_depth, walls, others, reach, h, max_range, min_range, out):
    """DepthRenderer.render_reference per column: the nearest wall, then the lower boxes in front
    of it resolved per pixel (front face, top or bottom), the same arithmetic in the same order."""
    far, near = np.float32(max_range), np.float32(min_range)  # c, s: NumPy's cos and sin of the yaw
    height, width = out.shape
    image = np.empty(height)
    near_walls = np.array([b for b in range(walls.shape[0]) if _near(walls, b, x, y, reach)], dtype=np.int64)
    near_others = np.array([b for b in range(others.shape[0]) if _near(others, b, x, y, reach)], dtype=np.int64)
    for u in range(width):
        dx = (c - s * tan_u[u]) / L[u]
        dy = (s + c * tan_u[u]) / L[u]
        s_hit = np.inf
        for b in near_walls:
            t0, t1 = slab(x, y, dx, dy, walls[b, 0], walls[b, 1], walls[b, 2], walls[b, 3])
            if t1 >= max(t0, 0.0) and max(t0, 0.0) < s_hit:
                s_hit = max(t0, 0.0)
        depth_wall = s_hit / L[u]
        for v in range(height):
            image[v] = min(plane_depth[v], depth_wall)
        for b in near_others:
            t0, t1 = slab(x, y, dx, dy, others[b, 0], others[b, 1], others[b, 2], others[b, 3])
            s0 = max(t0, 0.0)
            if not (t1 >= s0 and s0 / L[u] < depth_wall):
                continue
            z_in = s0 / L[u]
            z_out = t1 / L[u]
            z0, z1 = others[b, 4], others[b, 5]
            # Rows whose ray can meet the box have slopes k between these bounds (front face,
            # top, bottom); k is (v - cy) / f, so they are a band of rows, widened by 2 against
            # rounding. Each row in it is then tested exactly as the reference tests every row.
            v0, v1 = 0, height
            if z_in > 0:
                k_lo = min((h - z1) / z_in, (h - z1) / z_out)
                k_hi = max((h - z0) / z_in, (h - z0) / z_out)
                if np.isfinite(k_lo):
                    v0 = min(max(int(np.floor(cy + f * k_lo)) - 2, 0), height)
                if np.isfinite(k_hi):
                    v1 = min(max(int(np.ceil(cy + f * k_hi)) + 3, 0), height)
            for v in range(v0, v1):
                if image[v] <= z_in:  # every hit of this box is at z_in or beyond
                    continue
                kv = k[v]
                height_in = h - z_in * kv
                d = np.inf
                if height_in >= z0 and height_in <= z1:
                    d = z_in
                elif height_in > z1 and kv > 0:
                    z_top = (h - z1) / kv  # ray meets the top plane (descending rays)
                    if z_top <= z_out:
                        d = z_top
                elif height_in < z0 and kv < 0:
                    z_bot = (h - z0) / kv  # ray meets the bottom plane (ascending rays)
                    if z_bot <= z_out:
                        d = z_bot
                if d < image[v]:
                    image[v] = d
        for v in range(height):
            z = np.float32(image[v])
            if z > far:  # compared in float32, as NumPy compares a float32 image with a Python float
                z = np.float32(np.inf)
            elif min_range > 0 and z < near:
                z = np.float32(-np.inf)
            out[v, u] = z


def warm_up_kernels() -> None:
    walls = np.array([[-1.0, -1.0, 1.0, -0.9, 0.0, 3.0]])
    others = np.array([[0.5, -0.5, 0.7, 0.5, 0.0, 0.5]])
    out = np.empty((2, 2), dtype=np.float32)
    one = np.ones(2)
    _render_kernel(
        0.0, 0.0, 1.0, 0.0, one * 0.1, one, one * 0.1, 0.5, 10.0, one, walls, others, 10.0, 1.25, 10.0, 0.0, out
    )


kernels.register_warm_up(__name__, warm_up_kernels)
