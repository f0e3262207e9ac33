"""Occupancy mapping from depth and odometry (AV-WaN style), ROS-free.

Pipeline: a REP-118 depth image -> a point cloud in the agent frame (forward, left, up from the
floor) -> (a) an egocentric local map (what the agent sees now) and (b) an allocentric global map
in the ``odom`` frame (REP-105), accumulated over steps from *continuous* odometry poses, so the
same code serves the simulator, a real robot and a bag. The network sees an egocentric crop of
the global map; the planner sees its obstacle cells.

Conventions (all grids are row-major float32 / bool arrays):

- Global map: ``global_cells x global_cells`` cells of ``cell_size`` metres, indexed
  ``[row, col]`` with row = y index (row 0 at the smallest y, as ``nav_msgs/OccupancyGrid`` and
  :class:`avgen_sim.geometry.Raster`) and col = x index. The odom origin is the *centre* of cell
  ``(global_cells // 2, global_cells // 2)``: lattice points of the navigation grid (whole metres
  from the start pose) then lie on cell centres, far from cell boundaries, so a segment between
  two of them runs along one row / column of cells without rounding ambiguity.
- Egocentric grids (local map, crop): the agent faces *up*: row 0 is farthest ahead, column 0
  farthest to the agent's left. Cell ``(r, c)`` of a crop of side ``S`` is centred at
  ``forward = (S // 2 - r) * cell_size``, ``left = (S // 2 - c) * cell_size`` (the agent is the
  centre of cell ``(S // 2, S // 2)``; the same rule as the 9 x 9 waypoint grid of the planner
  and the acoustic map's crop: :mod:`avgen_perception.egocentric`).
  The local map (``local_cells`` = 31, 3.1 m) has the agent in the middle cell of its bottom
  (near) row: cell ``(r, c)`` is centred at ``forward = (31 - 1 - r) * cell_size``.
- Channels: ``[occupied, explored]``. A cell is *explored* in an observation when any valid depth
  point at or below the top of ``obstacle_band`` (floor, rug, wall, furniture) falls in it, and
  *occupied* when such a point lies inside the band. Points above the band (ceiling, wall
  cabinets) are ignored: the ceiling seen above a wardrobe says nothing about the wardrobe, and
  counting it would mark the wardrobe's cells explored-and-free. No free-space ray casting: the
  floor points themselves mark the free space (dense enough up to ~3 m at 128 x 128, which is
  why ``max_depth`` defaults to the 3.1 m of the local map), so nothing is marked explored that
  was not hit. Consequences worth knowing: the floor within ~1.25 m ahead is below the field of
  view (unexplored until seen from farther away), and so are low obstacles very close.
- The global map fuses every point within ``max_depth`` (the whole 90 deg view, up to 3.1 m
  ahead and as far to the sides), not only the 31 x 31 local window, and it transforms the
  points themselves with the continuous pose (no resampling of a rotated local map).

Fusion into the global map (``OccupancyConfig.fusion``):

- ``"average"`` (default, AV-WaN): a cell seen in the current observation takes the observed
  occupancy if it was never explored before, else the mean of the old value and the new one
  (0.5 / 0.5); cells not seen now keep their value. ``explored`` becomes 1 once seen.
  Averaging forgets a wrong or moved obstacle after two clear views; a thin obstacle sliver
  missed by the pixel grid in two successive views is forgotten too.
- ``"max"``: occupied = max(old, new) (OR of every observation): never forgets, best for a static
  world with exact odometry.

Obstacles for planning are cells with ``occupied >= 0.5`` and ``explored >= 0.5``.

Cost (measured with ``time.perf_counter`` over 4000 calls on a shared 2-core development VM,
128 x 128 depth of procedural home 12 at random continuous poses, ``pixel_stride`` 1): update
median 0.30 ms (p95 0.5 ms), :func:`depth_to_points` 0.06 ms, :meth:`OccupancyMap.local_map`
0.19 ms, :meth:`OccupancyMap.egocentric_crop` 0.33 ms at 200 x 200 and 1.7 ms at 400 x 400. The
update only touches the block of cells its points fall in (<= 63 x 63 at 3.1 m), so its cost does
not grow with the global map size; no pixel subsampling is needed. On a slower development VM
(CPU time, 900 updates in a training scene at node poses) the update takes 0.34 ms: 0.45 ms before
it masked the pixels above the band in the same pass as the invalid ones (``band_points``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from avgen_common.errors import MessageError
from avgen_perception.egocentric import egocentric_crop
from avgen_sim import kernels
from avgen_sim.depth import DepthCamera
from avgen_sim.geometry import Raster, rasterize
from avgen_sim.scene import Scene

OCCUPIED, EXPLORED = 0, 1  # channel order of the local map and the crop


@dataclass(frozen=True)
class OccupancyConfig:
    """Map geometry and mapping parameters (SI units)."""

    cell_size: float = 0.1  # [m], AV-WaN
    local_cells: int = 31  # egocentric local map side (3.1 m), AV-WaN
    global_cells: int = 400  # global map side (40 m at 0.1 m), centred on the odom origin
    crop_cells: int = 200  # side of the egocentric crop the network sees (200 on Replica, 400 on MP3D)
    obstacle_band: tuple[float, float] = (0.2, 1.5)  # heights [m] that stop the agent (as the nav graph)
    max_depth: float = 3.1  # [m] optical depth beyond which points are dropped (the local map's reach)
    pixel_stride: int = 1  # use every n-th pixel row and column (1 = all; the update is cheap enough)
    fusion: Literal["average", "max"] = "average"  # how a new local map merges into the global map
    obstacle_threshold: float = 0.5  # occupied-and-explored at or above this is an obstacle

    def __post_init__(self) -> None:
        if not self.cell_size > 0:
            raise ValueError(f"cell_size must be positive, got {self.cell_size}")
        for name in ("local_cells", "global_cells", "crop_cells", "pixel_stride"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        lo, hi = self.obstacle_band
        if not lo < hi:
            raise ValueError(f"obstacle_band must be (low, high) with low < high, got {self.obstacle_band}")
        if not self.max_depth > 0:
            raise ValueError(f"max_depth must be positive, got {self.max_depth}")
        if self.fusion not in ("average", "max"):
            raise ValueError(f"fusion must be 'average' or 'max', got {self.fusion!r}")

    @property
    def origin(self) -> tuple[float, float]:
        """Odom coordinates of the lower-left corner of global cell (0, 0)."""
        o = -(self.global_cells // 2 + 0.5) * self.cell_size
        return (o, o)

    @property
    def raster(self) -> Raster:
        """The global grid as a simulator :class:`Raster` (same cells, same row/col convention)."""
        return Raster(self.origin, self.cell_size, (self.global_cells, self.global_cells))


def _check_depth(depth: np.ndarray, camera: DepthCamera) -> np.ndarray:
    """A (H, W) float view of ``depth`` (accepts (H, W, 1) as the env observation), or ValueError."""
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.shape != (camera.height, camera.width):
        raise ValueError(
            f"depth image must have shape ({camera.height}, {camera.width}) or ({camera.height}, {camera.width}, 1) "
            f"for this camera, got {depth.shape}"
        )
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"depth image must be floating point metres (REP-118 32FC1), got dtype {depth.dtype}")
    return depth


class DepthProjector:
    """Back-projects depth images of one camera; the per-pixel ray slopes are computed once."""

    def __init__(self, camera: DepthCamera | None = None, max_depth: float = np.inf, pixel_stride: int = 1) -> None:
        self.camera = cam = camera or DepthCamera()
        self.max_depth = float(max_depth)
        self.stride = int(pixel_stride)
        f = cam.focal
        u = np.arange(0, cam.width, self.stride, dtype=np.float64)
        v = np.arange(0, cam.height, self.stride, dtype=np.float64)
        left = -(u - cam.cx) / f  # leftward offset per metre of depth (column u right of centre -> negative)
        down = (v - cam.cy) / f  # downward offset per metre of depth (row v below centre -> positive)
        self._left = np.broadcast_to(left[None, :], (len(v), len(u))).ravel().astype(np.float32)
        self._down = np.broadcast_to(down[:, None], (len(v), len(u))).ravel().astype(np.float32)

    def band_points(self, depth: np.ndarray, top: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Forward, left, up (float32, as :meth:`points`) of the valid pixels at most ``top`` high:
        one mask and one gather for the occupancy update, which ignores the points above the band."""
        depth = _check_depth(depth, self.camera)
        z = depth[:: self.stride, :: self.stride].ravel()
        up = np.float32(self.camera.sensor_height) - z * self._down  # NaN where z is NaN
        with np.errstate(invalid="ignore"):
            # the height is compared in float64, as the float64 points of points_in_odom are
            keep = np.isfinite(z) & (z > 0) & (z <= self.max_depth) & (up <= np.float64(top))
        z = z[keep].astype(np.float32, copy=False)
        return z, z * self._left[keep], up[keep]

    def points(self, depth: np.ndarray) -> np.ndarray:
        """(3, N) float32 rows forward, left, up (height above the floor) of the valid pixels.

        Invalid pixels are dropped: NaN, +/-inf (REP-118 no return / too close), depth <= 0 and
        depth > ``max_depth``."""
        depth = _check_depth(depth, self.camera)
        z = depth[:: self.stride, :: self.stride].ravel()
        with np.errstate(invalid="ignore"):
            keep = np.isfinite(z) & (z > 0) & (z <= self.max_depth)
        z = z[keep].astype(np.float32, copy=False)
        left = z * self._left[keep]
        up = np.float32(self.camera.sensor_height) - z * self._down[keep]
        return np.stack([z, left, up])


def depth_to_points(
    depth: np.ndarray, camera: DepthCamera | None = None, max_depth: float = np.inf, pixel_stride: int = 1
) -> np.ndarray:
    """Depth image -> (3, N) points (forward, left, up from the floor) in the agent frame [m].

    One-off convenience; :class:`OccupancyMap` keeps a :class:`DepthProjector` to avoid
    recomputing the ray slopes."""
    return DepthProjector(camera, max_depth, pixel_stride).points(depth)


def local_map(points: np.ndarray, config: OccupancyConfig | None = None) -> np.ndarray:
    """(2, L, L) float32 egocentric map [occupied, explored] of agent-frame points (3, N).

    The agent is the middle cell of the bottom row, facing up (see the module docstring)."""
    cfg = config or OccupancyConfig()
    n, res = cfg.local_cells, cfg.cell_size
    fwd = np.floor(points[0] / res + 0.5).astype(np.int64)
    lat = np.floor(points[1] / res + 0.5).astype(np.int64)
    row = (n - 1) - fwd
    col = n // 2 - lat
    inside = (row >= 0) & (row < n) & (col >= 0) & (col < n)
    lo, hi = cfg.obstacle_band
    inside &= points[2] <= hi
    lin = row[inside] * n + col[inside]
    band = points[2][inside] >= lo
    out = np.zeros((2, n * n), dtype=np.float32)
    out[EXPLORED, lin] = 1.0
    out[OCCUPIED, lin[band]] = 1.0
    return out.reshape(2, n, n)


def box_footprints_in_odom(boxes: np.ndarray, odom_in_map: tuple[float, float, float]) -> np.ndarray:
    """Box footprints (K, 4) expressed in an odom frame whose pose in the map frame is given.

    Only quarter-turn yaws keep boxes axis-aligned; other yaws raise ValueError."""
    x0, y0, yaw0 = (float(v) for v in odom_in_map)
    quarter = yaw0 / (0.5 * np.pi)
    k = round(quarter)
    if abs(quarter - k) > 1e-6:
        raise ValueError(f"ground truth needs an odom frame rotated by a multiple of 90 deg, got yaw {yaw0} rad")
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][k % 4]
    corners = np.stack([boxes[:, [0, 1]], boxes[:, [2, 1]], boxes[:, [0, 3]], boxes[:, [2, 3]]], axis=1) - np.array(
        [x0, y0]
    )
    # p_odom = R(-yaw0) (p_map - t)
    ox = c * corners[..., 0] + s * corners[..., 1]
    oy = -s * corners[..., 0] + c * corners[..., 1]
    return np.stack([ox.min(axis=1), oy.min(axis=1), ox.max(axis=1), oy.max(axis=1)], axis=1)


def ground_truth_occupancy(
    scene: Scene,
    config: OccupancyConfig | None = None,
    odom_in_map: tuple[float, float, float] = (0.0, 0.0, 0.0),
    conservative: bool = False,
    band: tuple[float, float] | None = None,
) -> np.ndarray:
    """Bool (global_cells, global_cells) grid of the scene's blocking geometry on the global map.

    ``odom_in_map``: pose of the odom frame in the scene's map frame (an episode's start pose;
    quarter-turn yaw only). ``conservative=False``: a cell is blocked when its centre lies inside a
    blocking box footprint (the nav graph's rule, :func:`avgen_sim.geometry.rasterize`);
    ``conservative=True``: when any part of the cell (boundary included) touches one - the set a
    point-based map can mark, so the map's occupied cells are a subset of it."""
    cfg = config or OccupancyConfig()
    boxes = scene.blocking_boxes(band or cfg.obstacle_band)
    feet = box_footprints_in_odom(boxes, odom_in_map) if len(boxes) else np.zeros((0, 4))
    if conservative and len(feet):
        grow = 0.5 * cfg.cell_size + 1e-6
        feet = feet + np.array([-grow, -grow, grow, grow])
    return rasterize(feet, cfg.raster)


class OccupancyMap:
    """Allocentric occupancy map in the ``odom`` frame, updated from depth + continuous odometry.

    ``occupied`` and ``explored`` are float32 (global_cells, global_cells) arrays in [0, 1]
    (see the module docstring for the grid convention and the fusion rule); they are views of
    ``grid`` (2, N, N), so modify them in place, never rebind them."""

    def __init__(self, config: OccupancyConfig | None = None, camera: DepthCamera | None = None) -> None:
        self.config = cfg = config or OccupancyConfig()
        self.camera = camera or DepthCamera()
        self.projector = DepthProjector(self.camera, cfg.max_depth, cfg.pixel_stride)
        n = cfg.global_cells
        self.grid = np.zeros((2, n, n), dtype=np.float32)  # [occupied, explored]
        self.occupied = self.grid[OCCUPIED]  # views: in-place updates keep them in sync
        self.explored = self.grid[EXPLORED]
        self.updates = 0
        self._marks: np.ndarray | None = None  # the compiled update's per-cell scratch (all 0 between calls)

    # -- frames --------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    @property
    def origin(self) -> tuple[float, float]:
        return self.config.origin

    @property
    def resolution(self) -> float:
        return self.config.cell_size

    def world_to_cell(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Odom coordinates -> integer (row, col) cell indices (may lie outside the grid)."""
        ox, oy = self.config.origin
        res = self.config.cell_size
        col = np.floor((np.asarray(x, dtype=np.float64) - ox) / res).astype(np.int64)
        row = np.floor((np.asarray(y, dtype=np.float64) - oy) / res).astype(np.int64)
        return row, col

    def cell_to_world(self, row: np.ndarray | int, col: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) -> odom coordinates (x, y) of the cell centre."""
        ox, oy = self.config.origin
        res = self.config.cell_size
        x = ox + (np.asarray(col, dtype=np.float64) + 0.5) * res
        y = oy + (np.asarray(row, dtype=np.float64) + 0.5) * res
        return x, y

    def inside(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        n = self.config.global_cells
        return (row >= 0) & (row < n) & (col >= 0) & (col < n)

    # -- mapping -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything (a new episode: a new odom frame)."""
        self.grid.fill(0.0)
        self.updates = 0

    def points_in_odom(self, depth: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
        """(3, N) float64 points x, y (odom) and height of one depth image taken at ``pose``."""
        px, py, yaw = _check_pose(pose)
        p = self.projector.points(depth).astype(np.float64)
        c, s = np.cos(yaw), np.sin(yaw)
        return np.stack([px + c * p[0] - s * p[1], py + s * p[0] + c * p[1], p[2]])

    def update(self, depth: np.ndarray, pose: tuple[float, float, float]) -> None:
        """Fuse one depth image (H, W) or (H, W, 1) taken at odometry pose (x, y, yaw)."""
        if kernels.compiled():
            image = _check_depth(depth, self.camera)
            if image.dtype == np.float32:  # what every sensor path delivers; others take the reference
                px, py, yaw = _check_pose(pose)
                cfg = self.config
                if self._marks is None:
                    self._marks = np.zeros((cfg.global_cells, cfg.global_cells), dtype=np.int8)
                proj = self.projector
                _update_kernel(
                    image, proj.stride, proj._left, proj._down, np.float32(self.camera.sensor_height),
                    np.float32(proj.max_depth), float(cfg.obstacle_band[0]), float(cfg.obstacle_band[1]),
                    px, py, np.cos(yaw), np.sin(yaw), cfg.origin[0], cfg.origin[1], cfg.cell_size,
                    cfg.fusion == "average", self.occupied, self.explored, self._marks,
                )  # fmt: skip
                self.updates += 1
                return
        self.update_reference(depth, pose)

    def update_reference(self, depth: np.ndarray, pose: tuple[float, float, float]) -> None:
        """:meth:`update` in NumPy (the reference path)."""
        cfg = self.config
        px, py, yaw = _check_pose(pose)
        lo, hi = cfg.obstacle_band
        # Points above the band (ceiling, wall cabinets) say nothing about the floor plan below them;
        # dropping them first leaves less to transform. The arithmetic is points_in_odom's and
        # world_to_cell's, in float64, so the cells are the same.
        fwd, left, up = (v.astype(np.float64) for v in self.projector.band_points(depth, hi))
        c, s = np.cos(yaw), np.sin(yaw)
        ox, oy = cfg.origin
        res = cfg.cell_size
        col = np.floor((px + c * fwd - s * left - ox) / res).astype(np.int64)
        row = np.floor((py + s * fwd + c * left - oy) / res).astype(np.int64)
        keep = self.inside(row, col)
        self.updates += 1
        if not keep.all():
            row, col, up = row[keep], col[keep], up[keep]
        if not len(row):
            return
        r0, r1 = int(row.min()), int(row.max()) + 1
        c0, c1 = int(col.min()), int(col.max()) + 1
        h, w = r1 - r0, c1 - c0
        lin = (row - r0) * w + (col - c0)
        band = up >= lo
        seen = np.bincount(lin, minlength=h * w).reshape(h, w) > 0
        hit = (np.bincount(lin[band], minlength=h * w).reshape(h, w) > 0).astype(np.float32)
        occ = self.occupied[r0:r1, c0:c1]
        exp = self.explored[r0:r1, c0:c1]
        # average: first view writes, later views 0.5 / 0.5; max: OR of every view
        fused = np.where(exp > 0, 0.5 * (occ + hit), hit) if cfg.fusion == "average" else np.maximum(occ, hit)
        # Kept in whole percent, the resolution of nav_msgs/OccupancyGrid: a map sent over ROS and
        # rebuilt on the other side is then exactly the map the training code sees.
        occ[seen] = np.rint(fused[seen] * 100.0) / 100.0
        exp[seen] = 1.0

    def local_map(self, depth: np.ndarray) -> np.ndarray:
        """(2, 31, 31) egocentric map [occupied, explored] of one depth image (no fusion)."""
        return local_map(self.projector.points(depth), self.config)

    def obstacles(self, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Bool grid of planning obstacles: occupied-and-explored at or above the threshold.

        ``window`` = (row0, row1, col0, col1) returns only that block (clipped to the grid), so a
        planner looking at a few metres around the agent does not pay for the whole map."""
        t = self.config.obstacle_threshold
        if window is None:
            return (self.occupied >= t) & (self.explored >= t)
        n = self.config.global_cells
        r0, r1, c0, c1 = (min(max(int(v), 0), n) for v in window)
        return (self.occupied[r0:r1, c0:c1] >= t) & (self.explored[r0:r1, c0:c1] >= t)

    # -- as an OccupancyGrid ---------------------------------------------------------------------
    def to_grid_values(self) -> np.ndarray:
        """int8 [row = y, col = x] as Nav2 publishes costmaps: 0..100 where explored (the occupancy
        probability in percent), -1 where never seen."""
        values = np.rint(self.occupied * 100.0).astype(np.int8)
        values[self.explored <= 0] = -1
        return values

    @classmethod
    def from_grid_values(
        cls, values: np.ndarray, resolution: float, origin: tuple[float, float], config: OccupancyConfig | None = None
    ) -> OccupancyMap:
        """The map an OccupancyGrid message describes (the inverse of :meth:`to_grid_values`)."""
        values = np.asarray(values)
        if values.ndim != 2 or values.shape[0] != values.shape[1] or values.size == 0:
            raise MessageError(f"occupancy grid must be square and not empty, got {values.shape}")
        if not (np.isfinite(resolution) and resolution > 0):
            raise MessageError(f"occupancy grid resolution is {resolution} m, expected a positive number")
        n = values.shape[0]
        base = config or OccupancyConfig()
        cfg = OccupancyConfig(**{**base.__dict__, "cell_size": float(resolution), "global_cells": int(n)})
        expected = cfg.origin
        if not (abs(origin[0] - expected[0]) <= 1e-6 and abs(origin[1] - expected[1]) <= 1e-6):  # NaN too
            raise MessageError(
                f"occupancy grid origin {tuple(origin)} is not centred on the odom origin (expected {expected})"
            )
        out = cls(cfg)
        known = values >= 0
        out.occupied[known] = values[known].astype(np.float32) / 100.0
        out.explored[known] = 1.0
        return out

    # -- what the network sees -----------------------------------------------------------------
    def egocentric_crop(self, pose: tuple[float, float, float], size: int | None = None) -> np.ndarray:
        """(2, size, size) float32 [occupied, explored] around ``pose``, the agent facing up.

        Nearest-cell sampling of the global map at the crop cell centres (exact cell copies when
        the pose is on a cell centre with a quarter-turn yaw); outside the global map reads 0:
        :func:`avgen_perception.egocentric.egocentric_crop`, with cells of the map's size."""
        size = int(size or self.config.crop_cells)
        if size < 1:
            raise ValueError(f"crop size must be at least 1, got {size}")
        return egocentric_crop(self.grid, self.config.origin, self.config.cell_size, _check_pose(pose), size)


def _check_pose(pose: tuple[float, float, float] | np.ndarray) -> tuple[float, float, float]:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"pose must be three finite numbers (x, y, yaw), got {pose!r}")
    return float(p[0]), float(p[1]), float(p[2])


# -- compiled kernels -------------------------------------------------------------------------------
@kernels.jit
def _update_kernel(
    depth, stride, left, down, sensor_height, max_depth, lo, hi, px, py, c, s, ox, oy, res, average, occ, exp, marks
):
    """OccupancyMap.update_reference per pixel: the same float32 back-projection, the same float64
    transform and cells, then each cell seen in this image fused once (``marks``: 1 seen, 2 hit)."""
    n = occ.shape[0]
    rows, cols = (depth.shape[0] + stride - 1) // stride, (depth.shape[1] + stride - 1) // stride
    touched = np.empty(rows * cols, dtype=np.int64)
    count = 0
    for i in range(rows):
        for j in range(cols):
            z = depth[i * stride, j * stride]
            p = i * cols + j
            up = sensor_height - z * down[p]
            if not (np.isfinite(z) and z > 0 and z <= max_depth and up <= hi):
                continue
            fwd = np.float64(z)
            lft = np.float64(z * left[p])
            col = int(np.floor((px + c * fwd - s * lft - ox) / res))
            row = int(np.floor((py + s * fwd + c * lft - oy) / res))
            if row < 0 or row >= n or col < 0 or col >= n:
                continue
            if marks[row, col] == 0:
                touched[count] = row * n + col
                count += 1
                marks[row, col] = 1
            if np.float64(up) >= lo:
                marks[row, col] = 2
    for t in range(count):
        row, col = touched[t] // n, touched[t] % n
        hit = np.float32(1.0) if marks[row, col] == 2 else np.float32(0.0)
        marks[row, col] = 0
        if average:
            fused = np.float32(0.5) * (occ[row, col] + hit) if exp[row, col] > 0 else hit
        else:
            fused = max(occ[row, col], hit)
        occ[row, col] = np.float32(np.rint(fused * np.float32(100.0))) / np.float32(100.0)
        exp[row, col] = np.float32(1.0)


def warm_up_kernels() -> None:
    grid = OccupancyMap(OccupancyConfig(global_cells=8), DepthCamera(width=4, height=4))
    grid.update(np.ones((4, 4), dtype=np.float32), (0.0, 0.0, 0.0))


kernels.register_warm_up(__name__, warm_up_kernels)
