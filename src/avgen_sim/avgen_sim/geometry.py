"""Geometry kernels shared by depth rendering, the navigation graph and acoustics.

The slab tests have a NumPy reference and a compiled kernel (:mod:`avgen_sim.kernels`) that does
the same operations per ray and box, so both give the same intervals to the last bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avgen_sim import kernels


@dataclass(frozen=True)
class Raster:
    """A grid over the floor plan: cell (row i, col j) covers
    ``[ox + j*res, ox + (j+1)*res) x [oy + i*res, oy + (i+1)*res)`` (row 0 at the bottom, y up)."""

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]  # rows, cols

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """Integer (row, col) of points ``(..., 2)``; may be outside the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """x of every column centre, y of every row centre."""
        xs = self.origin[0] + (np.arange(self.shape[1]) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(self.shape[0]) + 0.5) * self.resolution
        return xs, ys

    @classmethod
    def covering(
        cls, bounds: tuple[float, float, float, float], resolution: float, origin: tuple[float, float] | None = None
    ) -> Raster:
        """The smallest grid of ``resolution`` (aligned to ``origin`` if given) covering bounds."""
        xmin, ymin, xmax, ymax = bounds
        if origin is None:
            origin = (xmin, ymin)
        ox = origin[0] + np.floor((xmin - origin[0]) / resolution + 1e-9) * resolution
        oy = origin[1] + np.floor((ymin - origin[1]) / resolution + 1e-9) * resolution
        cols = int(np.ceil((xmax - ox) / resolution - 1e-9))
        rows = int(np.ceil((ymax - oy) / resolution - 1e-9))
        return cls((float(ox), float(oy)), float(resolution), (max(rows, 1), max(cols, 1)))


def rasterize(boxes: np.ndarray, raster: Raster) -> np.ndarray:
    """Boolean grid: True where a cell's centre lies inside any box (floor-plan footprint)."""
    grid = np.zeros(raster.shape, dtype=bool)
    if len(boxes) == 0:
        return grid
    res, (ox, oy) = raster.resolution, raster.origin
    # Cell j's centre is ox + (j + 0.5) res; it is inside [x0, x1) when j in [ceil((x0-ox)/res - .5), ...).
    c0 = np.ceil((boxes[:, 0] - ox) / res - 0.5 - 1e-9).astype(np.int64)
    c1 = np.ceil((boxes[:, 2] - ox) / res - 0.5 - 1e-9).astype(np.int64)
    r0 = np.ceil((boxes[:, 1] - oy) / res - 0.5 - 1e-9).astype(np.int64)
    r1 = np.ceil((boxes[:, 3] - oy) / res - 0.5 - 1e-9).astype(np.int64)
    rows, cols = raster.shape
    c0, c1 = np.clip(c0, 0, cols), np.clip(c1, 0, cols)
    r0, r1 = np.clip(r0, 0, rows), np.clip(r1, 0, rows)
    # Difference-array fill: O(boxes + cells) whatever the box sizes.
    diff = np.zeros((rows + 1, cols + 1), dtype=np.int32)
    keep = (c1 > c0) & (r1 > r0)
    np.add.at(diff, (r0[keep], c0[keep]), 1)
    np.add.at(diff, (r0[keep], c1[keep]), -1)
    np.add.at(diff, (r1[keep], c0[keep]), -1)
    np.add.at(diff, (r1[keep], c1[keep]), 1)
    grid[:] = np.cumsum(np.cumsum(diff, axis=0), axis=1)[:rows, :cols] > 0
    return grid


def ray_box_intervals(origin: np.ndarray, dirs: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slab test of 2-D rays against box footprints.

    origin: (2,) or (R, 2); dirs: (R, 2) unit vectors; boxes: (K, >=4).
    Returns ``t_enter, t_exit`` of shape (R, K) in metres along each ray; a ray misses a box when
    ``t_exit < max(t_enter, 0)``. A ray starting inside a box has ``t_enter < 0``.
    """
    if kernels.compiled():
        origins = np.asarray(origin, dtype=np.float64).reshape(-1, 2)
        dirs = np.asarray(dirs, dtype=np.float64)
        if len(origins) not in (1, len(dirs)):
            raise ValueError(f"ray_box_intervals: {len(origins)} origins for {len(dirs)} rays (need 1 or one per ray)")
        boxes = np.asarray(boxes, dtype=np.float64)
        t_enter = np.empty((len(dirs), len(boxes)))
        t_exit = np.empty((len(dirs), len(boxes)))
        _ray_box_kernel(origins, dirs, boxes, t_enter, t_exit)
        return t_enter, t_exit
    return ray_box_intervals_reference(origin, dirs, boxes)


def ray_box_intervals_reference(
    origin: np.ndarray, dirs: np.ndarray, boxes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ray_box_intervals` in NumPy (the reference path)."""
    origin = np.asarray(origin, dtype=np.float64)
    ox = origin[..., 0].reshape(-1, 1)
    oy = origin[..., 1].reshape(-1, 1)
    dx = dirs[:, 0:1]
    dy = dirs[:, 1:2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_x = np.where(np.abs(dx) > 1e-12, 1.0 / dx, np.inf)
        inv_y = np.where(np.abs(dy) > 1e-12, 1.0 / dy, np.inf)
        tx0 = (boxes[None, :, 0] - ox) * inv_x
        tx1 = (boxes[None, :, 2] - ox) * inv_x
        ty0 = (boxes[None, :, 1] - oy) * inv_y
        ty1 = (boxes[None, :, 3] - oy) * inv_y
    tmin_x, tmax_x = np.minimum(tx0, tx1), np.maximum(tx0, tx1)
    tmin_y, tmax_y = np.minimum(ty0, ty1), np.maximum(ty0, ty1)
    # Rays parallel to an axis: inside the slab -> (-inf, inf), outside -> empty (inf, -inf).
    par_x = ~np.isfinite(inv_x)
    if par_x.any():
        inside = (boxes[None, :, 0] <= ox) & (ox <= boxes[None, :, 2])
        par_x = np.broadcast_to(par_x, tmin_x.shape)
        tmin_x = np.where(par_x, np.where(inside, -np.inf, np.inf), tmin_x)
        tmax_x = np.where(par_x, np.where(inside, np.inf, -np.inf), tmax_x)
    par_y = ~np.isfinite(inv_y)
    if par_y.any():
        inside = (boxes[None, :, 1] <= oy) & (oy <= boxes[None, :, 3])
        par_y = np.broadcast_to(par_y, tmin_y.shape)
        tmin_y = np.where(par_y, np.where(inside, -np.inf, np.inf), tmin_y)
        tmax_y = np.where(par_y, np.where(inside, np.inf, -np.inf), tmax_y)
    t_enter = np.maximum(tmin_x, tmin_y)
    t_exit = np.minimum(tmax_x, tmax_y)
    return t_enter, t_exit


def segments_blocked(p: np.ndarray, q: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """For segments p[i] -> q[i] (M, 2): True where the segment crosses any box footprint."""
    if len(boxes) == 0 or len(p) == 0:
        return np.zeros(len(p), dtype=bool)
    if kernels.compiled():
        p, q = (np.ascontiguousarray(a) for a in np.broadcast_arrays(np.asarray(p, float), np.asarray(q, float)))
        out = np.empty(len(p), dtype=np.bool_)
        _segments_kernel(p, q, np.asarray(boxes, dtype=np.float64), out)
        return out
    d = q - p
    length = np.linalg.norm(d, axis=1)
    safe = np.where(length > 0, length, 1.0)
    dirs = d / safe[:, None]
    t_enter, t_exit = ray_box_intervals(p, dirs, boxes)
    hit = (t_exit >= np.maximum(t_enter, 0.0)) & (t_enter <= length[:, None])
    return hit.any(axis=1)


# -- compiled kernels -------------------------------------------------------------------------------
@kernels.helper
def slab_axis(o: float, d: float, lo: float, hi: float) -> tuple[float, float]:
    """One axis of :func:`slab`: the interval of t where o + t d lies in [lo, hi]."""
    if abs(d) > 1e-12:
        inv = 1.0 / d
        a = (lo - o) * inv
        b = (hi - o) * inv
        return min(a, b), max(a, b)
    if lo <= o and o <= hi:
        return -np.inf, np.inf
    return np.inf, -np.inf


@kernels.helper
def slab(ox: float, oy: float, dx: float, dy: float, x0: float, y0: float, x1: float, y1: float) -> tuple[float, float]:
    """(t_enter, t_exit) of one ray and one box footprint, as :func:`ray_box_intervals_reference`
    computes them: the inverse direction per axis, or for a ray parallel to an axis (component
    within 1e-12 of 0) the whole line when the origin is inside that slab, and nothing otherwise."""
    tmin_x, tmax_x = slab_axis(ox, dx, x0, x1)
    tmin_y, tmax_y = slab_axis(oy, dy, y0, y1)
    return max(tmin_x, tmin_y), min(tmax_x, tmax_y)


@kernels.jit
def _ray_box_kernel(origins, dirs, boxes, t_enter, t_exit):
    one = origins.shape[0] == 1
    for i in range(dirs.shape[0]):
        o = 0 if one else i
        for k in range(boxes.shape[0]):
            t_enter[i, k], t_exit[i, k] = slab(
                origins[o, 0], origins[o, 1], dirs[i, 0], dirs[i, 1], boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
            )


@kernels.helper
def segment_blocked(px: float, py: float, qx: float, qy: float, boxes) -> bool:
    """:func:`segments_blocked` for one segment, stopping at the first box it crosses."""
    dx = qx - px
    dy = qy - py
    length = np.sqrt(dx * dx + dy * dy)
    safe = length if length > 0 else 1.0
    dx, dy = dx / safe, dy / safe
    for k in range(boxes.shape[0]):
        t0, t1 = slab(px, py, dx, dy, boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3])
        if t1 >= max(t0, 0.0) and t0 <= length:
            return True
    return False


@kernels.jit
def _segments_kernel(p, q, boxes, out):
    for i in range(p.shape[0]):
        out[i] = segment_blocked(p[i, 0], p[i, 1], q[i, 0], q[i, 1], boxes)


def warm_up_kernels() -> None:
    box = np.array([[0.0, 0.0, 1.0, 1.0]])
    ray_box_intervals(np.zeros(2), np.array([[1.0, 0.0]]), box)
    segments_blocked(np.zeros((1, 2)), np.ones((1, 2)), box)


kernels.register_warm_up(__name__, warm_up_kernels)
