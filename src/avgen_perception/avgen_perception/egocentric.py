"""The egocentric crop: the window of an ``odom``-frame grid around the agent, in the agent's frame.

One convention for every map the network sees (the occupancy map, the acoustic map) and the same
as the planner's 9 x 9 waypoint grid (REP-103: x ahead, y left, yaw counter-clockwise from the
odom x axis):

- The source grid is indexed ``[..., row, col]`` with row = y index (row 0 at the smallest y, as
  ``nav_msgs/OccupancyGrid``) and col = x index; ``origin`` is the odom (x, y) of the lower-left
  corner of cell ``(0, 0)``, and cell ``(row, col)`` covers
  ``[ox + col * cell, ox + (col + 1) * cell) x [oy + row * cell, oy + (row + 1) * cell)``.
- The crop faces *up*: row 0 is farthest ahead of the agent, column 0 farthest to its left. Cell
  ``(r, c)`` of a crop of side ``S`` is centred at ``forward = (S // 2 - r) * cell`` and
  ``left = (S // 2 - c) * cell`` in the agent frame, so the agent is the centre of cell
  ``(S // 2, S // 2)`` (for an even ``S``, the cell just behind and right of the crop's centre).
- Each crop cell reads the source cell its centre falls in (nearest-cell sampling: exact cell
  copies when the pose is on a cell centre with a quarter-turn yaw); outside the grid reads
  ``fill``.

Example: on a 5 x 5 grid centred on the odom origin, at pose (0, 0, 0) a 3 x 3 crop's row 0 is
the source column x = +1 read from y = +1 (left) to y = -1 (right), and at yaw pi / 2 (facing +y)
its row 0 is the source row y = +1 read from x = -1 (left) to x = +1 (right).
"""

from __future__ import annotations

import numpy as np


def egocentric_crop(
    grid: np.ndarray,
    origin: tuple[float, float],
    cell_size: float,
    pose: tuple[float, float, float],
    size: int,
    fill: float = 0.0,
) -> np.ndarray:
    """(..., size, size) crop of ``grid`` (..., rows, cols) around ``pose`` (x, y, yaw) in the odom
    frame, the agent facing row 0, in the grid's dtype (the convention is in the module docstring).

    The crop grid is an affine image of the map grid, so the cell coordinates are an outer sum of
    two 1-D ramps (no per-cell trigonometry)."""
    px, py, yaw = pose
    ox, oy = origin
    k = size // 2 - np.arange(size, dtype=np.float64)  # row r -> forward k[r], col c -> left k[c] (cells)
    c, s = np.cos(yaw), np.sin(yaw)
    col = np.floor((px - ox) / cell_size + (c * k)[:, None] - (s * k)[None, :]).astype(np.int64)
    row = np.floor((py - oy) / cell_size + (s * k)[:, None] + (c * k)[None, :]).astype(np.int64)
    rows, cols = grid.shape[-2:]
    ok = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    flat = np.where(ok, row * cols + col, 0).ravel()
    lead = grid.shape[:-2]
    out = np.take(grid.reshape(*lead, rows * cols), flat, axis=-1)
    if not ok.all():
        out[..., ~ok.ravel()] = fill
    return out.reshape(*lead, size, size)
