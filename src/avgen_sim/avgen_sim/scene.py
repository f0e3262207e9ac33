"""Scenes: 2.5-D indoor worlds made of axis-aligned boxes between a floor and a ceiling.

A scene is what every other part of the simulator reads: the depth renderer casts rays against
its boxes, the navigation graph rasterises the boxes that block the agent, the acoustics model
reflects sound off them. Boxes are ``[x0, y0, x1, y1, z0, z1]`` in metres in the scene (``map``)
frame, x east / y north / z up (REP-103). Walls span floor to ceiling; furniture spans any
height interval, so a rug (below the obstacle band), a table top (inside it) and a wall cabinet
(above it) are all representable.

Scenes are saved as JSON (``avgen-scene`` format, versioned) and reload bit-exactly.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avgen_sim.errors import SceneError, in_file

SCENE_FORMAT = "avgen-scene"
SCENE_VERSION = 1

# Box kinds: what a box is, for pictures, statistics and acoustic materials.
WALL, FURNITURE, CLUTTER, FIXTURE = 0, 1, 2, 3


@dataclass(frozen=True)
class Room:
    """A room of a generated home: its name, type and floor rectangle (inside the walls)."""

    name: str
    kind: str
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass(frozen=True)
class Door:
    """An opening in a wall: the gap's rectangle in the floor plan (zero-thickness along the wall
    normal is allowed) and the rooms it joins. Sound goes through doors (acoustic portals)."""

    x0: float
    y0: float
    x1: float
    y1: float
    rooms: tuple[str, str] = ("", "")

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))

    @property
    def width(self) -> float:
        return max(self.x1 - self.x0, self.y1 - self.y0)


@dataclass
class Scene:
    """A 2.5-D world: boxes between a floor (z = 0) and a ceiling, inside ``bounds``.

    Outside ``bounds`` nothing is navigable. ``raster`` (optional ``(origin_x, origin_y,
    resolution)``) is the native grid of scenes made from occupancy maps: rasterising on it
    reproduces the map's cells exactly.
    """

    scene_id: str
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax [m]
    ceiling_height: float
    boxes: np.ndarray  # (K, 6) float64: x0, y0, x1, y1, z0, z1
    kinds: np.ndarray  # (K,) int8, one of WALL / FURNITURE / CLUTTER / FIXTURE
    labels: list[str]
    rooms: list[Room] = field(default_factory=list)
    doors: list[Door] = field(default_factory=list)
    source: dict = field(default_factory=dict)
    raster: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        self.boxes = np.asarray(self.boxes, dtype=np.float64).reshape(-1, 6)
        self.kinds = np.asarray(self.kinds, dtype=np.int8).reshape(-1)
        if len(self.kinds) != len(self.boxes) or len(self.labels) != len(self.boxes):
            raise SceneError(f"scene {self.scene_id}: boxes, kinds and labels differ in length")
        if not self.ceiling_height > 0:
            raise SceneError(f"scene {self.scene_id}: ceiling height must be positive")
        bad = (self.boxes[:, 2] <= self.boxes[:, 0]) | (self.boxes[:, 3] <= self.boxes[:, 1])
        bad |= self.boxes[:, 5] <= self.boxes[:, 4]
        if bad.any():
            raise SceneError(f"scene {self.scene_id}: box {int(np.argmax(bad))} has zero or negative size")

    # -- queries ---------------------------------------------------------------------------
    @property
    def size(self) -> tuple[float, float]:
        return (self.bounds[2] - self.bounds[0], self.bounds[3] - self.bounds[1])

    def blocking_boxes(self, band: tuple[float, float]) -> np.ndarray:
        """Boxes that intersect the height band ``[lo, hi]``: what stops an agent of that height."""
        lo, hi = band
        keep = (self.boxes[:, 5] > lo) & (self.boxes[:, 4] < hi)
        return self.boxes[keep]

    def room_at(self, x: float, y: float) -> Room | None:
        for room in self.rooms:
            if room.contains(x, y):
                return room
        return None

    def inside(self, x: float, y: float) -> bool:
        xmin, ymin, xmax, ymax = self.bounds
        return xmin <= x <= xmax and ymin <= y <= ymax

    def checksum(self) -> str:
        """SHA-256 of the canonical JSON form: identical scenes have identical checksums."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self) -> dict:
        data = {
            "format": SCENE_FORMAT,
            "version": SCENE_VERSION,
            "scene_id": self.scene_id,
            "bounds": [float(v) for v in self.bounds],
            "ceiling_height": float(self.ceiling_height),
            "boxes": self.boxes.tolist(),
            "kinds": self.kinds.astype(int).tolist(),
            "labels": list(self.labels),
            "rooms": [[r.name, r.kind, r.x0, r.y0, r.x1, r.y1] for r in self.rooms],
            "doors": [[d.x0, d.y0, d.x1, d.y1, d.rooms[0], d.rooms[1]] for d in self.doors],
            "source": self.source,
        }
        if self.raster is not None:
            data["raster"] = [float(v) for v in self.raster]
        return data

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), separators=(",", ":")))
        return path

    @classmethod
    def from_dict(cls, data: dict, origin: str = "<dict>") -> Scene:
        if not isinstance(data, dict) or data.get("format") != SCENE_FORMAT:
            raise SceneError(in_file(origin, f"not an {SCENE_FORMAT} file (missing 'format': '{SCENE_FORMAT}')"))
        version = data.get("version")
        if version != SCENE_VERSION:
            raise SceneError(
                in_file(origin, f"scene file version {version!r} is not supported (this build reads {SCENE_VERSION})")
            )
        try:
            raster = tuple(float(v) for v in data["raster"]) if data.get("raster") is not None else None
            return cls(
                scene_id=str(data["scene_id"]),
                bounds=tuple(float(v) for v in data["bounds"]),
                ceiling_height=float(data["ceiling_height"]),
                boxes=np.asarray(data["boxes"], dtype=np.float64).reshape(-1, 6),
                kinds=np.asarray(data["kinds"], dtype=np.int8),
                labels=[str(v) for v in data["labels"]],
                rooms=[Room(str(r[0]), str(r[1]), *map(float, r[2:6])) for r in data.get("rooms", [])],
                doors=[Door(*map(float, d[:4]), rooms=(str(d[4]), str(d[5]))) for d in data.get("doors", [])],
                source=dict(data.get("source", {})),
                raster=raster,
            )
        except SceneError as exc:
            raise SceneError(in_file(origin, str(exc))) from None
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise SceneError(in_file(origin, f"malformed scene file ({type(exc).__name__}: {exc})")) from None

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise SceneError(in_file(path, f"cannot read scene file ({exc.strerror or exc})")) from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SceneError(in_file(path, f"not valid JSON (line {exc.lineno}: {exc.msg})")) from None
        return cls.from_dict(data, origin=path)
