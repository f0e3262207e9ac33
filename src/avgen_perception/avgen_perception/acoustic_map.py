"""AV-WaN's acoustic map: the sound intensity heard at each place, kept in the ``odom`` frame.

One cell per navigation-grid cell (1 m by default); cell centres lie on the grid nodes, since
the odom origin is the start pose, which is a node. Each step writes the intensity heard at the
agent's cell: the first visit writes, later visits average 0.5 / 0.5 with the stored value.
Poses are continuous (odometry), so a robot between nodes writes the cell it is in.

The network sees a 20 x 20 egocentric crop: row 0 is farthest ahead of the agent, the agent sits
at row 10, column 10 (the cell just right of centre, as the crop has even size), column 0 is
farthest to its left - the same orientation as the occupancy crop and the 9 x 9 waypoint grid
(:mod:`avgen_perception.egocentric`).
Unvisited cells are 0 in the crop and NaN in :attr:`AcousticMap.values`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avgen_perception.egocentric import egocentric_crop
from avgen_sim.features import intensity as audio_intensity


@dataclass(frozen=True)
class AcousticMapConfig:
    resolution: float = 1.0  # m per cell = navigation-grid step
    size: int = 101  # cells per side (odd, so the odom origin is a cell centre)
    crop: int = 20  # cells per side of the egocentric crop the network sees


class AcousticMap:
    def __init__(self, config: AcousticMapConfig | None = None) -> None:
        self.config = cfg = config or AcousticMapConfig()
        if cfg.size % 2 == 0:
            raise ValueError("the acoustic map size must be odd (the odom origin is a cell centre)")
        self.values = np.full((cfg.size, cfg.size), np.nan, dtype=np.float32)  # [row = y, col = x]
        self.half = cfg.size // 2

    def reset(self) -> None:
        self.values.fill(np.nan)

    @property
    def origin(self) -> tuple[float, float]:
        """Odom position of cell (0, 0)'s corner (nav_msgs/MapMetaData convention)."""
        r = self.config.resolution
        return (-(self.half + 0.5) * r, -(self.half + 0.5) * r)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        r = self.config.resolution
        col = int(np.floor(x / r + 0.5)) + self.half
        row = int(np.floor(y / r + 0.5)) + self.half
        if 0 <= row < self.config.size and 0 <= col < self.config.size:
            return row, col
        return None

    def write(self, x: float, y: float, value: float) -> bool:
        """Record an intensity heard at odom (x, y). Returns False if outside the map."""
        if not np.isfinite(value):
            raise ValueError(f"intensity must be finite, got {value}")
        cell = self.cell_of(x, y)
        if cell is None:
            return False
        old = self.values[cell]
        self.values[cell] = value if np.isnan(old) else 0.5 * old + 0.5 * value
        return True

    def update(self, audio: np.ndarray, pose: np.ndarray) -> float:
        """Intensity of (2, samples) audio heard at pose (x, y, yaw), written into the map."""
        value = float(audio_intensity(audio))
        self.write(float(pose[0]), float(pose[1]), value)
        return value

    def egocentric_crop(self, pose: np.ndarray, size: int | None = None) -> np.ndarray:
        """(size, size) float32 crop around the agent, rotated so the agent faces row 0
        (:func:`avgen_perception.egocentric.egocentric_crop`, cells of the map's resolution);
        unvisited cells and cells outside the map read 0."""
        size = size or self.config.crop
        x, y, yaw = (float(v) for v in pose[:3])
        crop = egocentric_crop(self.values, self.origin, self.config.resolution, (x, y, yaw), size)
        return np.nan_to_num(crop, nan=0.0)
