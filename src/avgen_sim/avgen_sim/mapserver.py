"""Scenes from ROS ``map_server`` maps (YAML + PGM/PNG), read exactly as nav2_map_server does.

YAML keys: ``image`` (relative to the YAML file), ``resolution``, ``origin`` [x, y, yaw],
``occupied_thresh``, ``free_thresh``, ``negate`` (int or bool) and optional ``mode`` (trinary,
scale or raw; default trinary). A pixel's shade is the mean of its colour channels in [0, 1]
(in trinary mode the opacity is averaged in); occupancy is ``shade`` if negate else
``1 - shade``; then trinary: > occupied_thresh occupied, < free_thresh free, else unknown;
scale: like trinary but in-between values scaled to 1..99 and transparent pixels unknown;
raw: the value ``round(shade * 255)`` itself, unknown above 100. Image row 0 is the top of the
map (largest y), as in map_server.

Occupied cells (values >= ``lethal``) become walls of ``wall_height``; unknown cells become
walls too (the agent cannot go there and a depth camera sees nothing behind them), unless
``unknown_is_free``. Neighbouring cells are merged into rectangles so a map of millions of cells
renders with a few thousand boxes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from avgen_sim.errors import SceneError, in_file
from avgen_sim.scene import WALL, Scene

FREE, OCCUPIED, UNKNOWN = 0, 100, -1
MODES = ("trinary", "scale", "raw")
MIN_RESOLUTION, MAX_RESOLUTION = 1e-3, 10.0  # m per cell: 1 mm (a scanned floor plan) to 10 m


@dataclass(frozen=True)
class MapMetadata:
    image: Path
    resolution: float
    origin: tuple[float, float, float]
    occupied_thresh: float
    free_thresh: float
    negate: bool
    mode: str


def read_map_yaml(path: str | Path) -> MapMetadata:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SceneError(in_file(path, f"cannot read map YAML ({exc.strerror or exc})")) from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SceneError(in_file(path, f"not valid YAML ({str(exc).splitlines()[0]})")) from None
    if not isinstance(doc, dict):
        raise SceneError(in_file(path, "a map YAML must be a mapping with keys image, resolution, origin, ..."))

    def get(key: str, kind, required: bool = True, default=None):
        if key not in doc:
            if required:
                raise SceneError(in_file(path, f"missing required key '{key}'"))
            return default
        value = doc[key]
        try:
            if kind is bool:
                if isinstance(value, bool):
                    return value
                if isinstance(value, int) and value in (0, 1):
                    return bool(value)
                raise ValueError
            if kind is float:
                if isinstance(value, bool):
                    raise ValueError
                return float(value)
            return kind(value)
        except (TypeError, ValueError):
            raise SceneError(in_file(path, f"key '{key}' has the wrong type ({value!r})")) from None

    image = get("image", str)
    if not image:
        raise SceneError(in_file(path, "the image tag is empty"))
    resolution = get("resolution", float)
    if not resolution > 0:
        raise SceneError(in_file(path, f"resolution must be positive, not {resolution}"))
    if not MIN_RESOLUTION <= resolution <= MAX_RESOLUTION:  # inf, 1e9, 1e-12: no floor plan is drawn so
        raise SceneError(
            in_file(
                path, f"resolution {resolution} m per cell is absurd (expected {MIN_RESOLUTION} to {MAX_RESOLUTION} m)"
            )
        )
    origin = doc.get("origin")
    if "origin" not in doc:
        raise SceneError(in_file(path, "missing required key 'origin'"))
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise SceneError(in_file(path, f"value of the 'origin' tag should have 3 elements, not {origin!r}"))
    try:
        origin = tuple(float(v) for v in origin)
    except (TypeError, ValueError):
        raise SceneError(in_file(path, f"origin must be three numbers, not {origin!r}")) from None
    if not all(math.isfinite(v) for v in origin):
        raise SceneError(in_file(path, f"origin must be three finite numbers, not {list(origin)}"))
    occupied = get("occupied_thresh", float)
    free = get("free_thresh", float)
    if not 0.0 <= free < occupied <= 1.0:
        raise SceneError(in_file(path, f"need 0 <= free_thresh < occupied_thresh <= 1 (got {free}, {occupied})"))
    negate = get("negate", bool)
    mode = str(get("mode", str, required=False, default="trinary")).lower()
    if mode not in MODES:
        raise SceneError(in_file(path, f"mode must be one of {', '.join(MODES)}, not '{mode}'"))
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    return MapMetadata(image_path, resolution, origin, occupied, free, negate, mode)


MAX_MAP_PIXELS = 25_000_000  # a 250 m x 250 m floor at 5 cm: the reader's float arrays stay under 1 GB


def read_occupancy(meta: MapMetadata) -> np.ndarray:
    """OccupancyGrid values (int8: 0..100, -1 unknown), row 0 = smallest y (as msg.data). An image
    whose header claims more than MAX_MAP_PIXELS is refused before it is decoded."""
    from PIL import Image, UnidentifiedImageError

    if meta.image.is_dir():
        raise SceneError(in_file(meta.image, "map image is a folder, not a file"))
    try:
        with Image.open(meta.image) as img:
            w, h = img.size
            if w * h > MAX_MAP_PIXELS:
                raise SceneError(
                    in_file(
                        meta.image,
                        f"map image is {w} x {h} pixels, more than the {MAX_MAP_PIXELS / 1e6:.0f} M this reader "
                        "takes (a 250 m x 250 m floor at 5 cm): crop or downsample it",
                    )
                )
            img.load()
            bands = img.getbands()
            mode = img.mode
            arr = np.asarray(img)
    except FileNotFoundError:
        raise SceneError(in_file(meta.image, "map image not found")) from None
    except Image.DecompressionBombError as exc:  # PIL's own limit, checked as it opens the file
        raise SceneError(in_file(meta.image, f"map image is too large ({exc}): crop or downsample it")) from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise SceneError(in_file(meta.image, f"cannot read map image ({exc})")) from None
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.size == 0:
        raise SceneError(in_file(meta.image, "map image is empty"))
    if mode.startswith("I;16") or arr.dtype == np.uint16:
        max_value = 65535.0
    elif arr.dtype == bool:
        max_value = 1.0
    elif mode in ("I", "F"):
        raise SceneError(in_file(meta.image, f"unsupported image mode {mode} (use 8-bit gray or RGB)"))
    else:
        max_value = 255.0
    values = arr.astype(np.float64) / max_value
    has_alpha = "A" in bands
    colour = values[:, :, : (len(bands) - 1 if has_alpha else len(bands))]
    channels = [colour[:, :, i] for i in range(colour.shape[2])]
    if has_alpha and meta.mode == "trinary":
        channels.append(values[:, :, -1])  # opacity averaged in, as map_server does
    shade = np.mean(channels, axis=0)
    occ = shade if meta.negate else 1.0 - shade
    out = np.full(shade.shape, UNKNOWN, dtype=np.int8)
    if meta.mode == "raw":
        pct = np.round(shade * 255.0)
        ok = (pct >= FREE) & (pct <= OCCUPIED)
        out[ok] = pct[ok].astype(np.int8)
    else:
        occupied = occ > meta.occupied_thresh
        free = occ < meta.free_thresh
        out[occupied] = OCCUPIED
        out[free] = FREE
        if meta.mode == "scale":
            mid = ~occupied & ~free
            out[mid] = np.rint((occ[mid] - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh) * 100.0)
            if has_alpha:
                out[values[:, :, -1] < 1.0] = UNKNOWN
    return out[::-1].copy()  # image row 0 is the top of the map


def merge_cells(mask: np.ndarray) -> np.ndarray:
    """Cover the True cells of a grid by disjoint rectangles ``(row0, col0, row1, col1)``
    (half-open): runs along rows, then identical runs on consecutive rows joined."""
    rows, cols = mask.shape
    padded = np.zeros((rows, cols + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    edges = np.diff(padded, axis=1)
    r_start, c_start = np.nonzero(edges == 1)
    _, c_end = np.nonzero(edges == -1)
    bounds = np.searchsorted(r_start, np.arange(rows + 1))
    out: list[tuple[int, int, int, int]] = []
    previous: dict[tuple[int, int], int] = {}  # run (c0, c1) of the previous row -> first row
    for r in range(rows):
        lo, hi = bounds[r], bounds[r + 1]
        current = {}
        for c0, c1 in zip(c_start[lo:hi].tolist(), c_end[lo:hi].tolist(), strict=True):
            current[(c0, c1)] = previous.pop((c0, c1), r)
        out.extend((r0, c0, r, c1) for (c0, c1), r0 in previous.items())
        previous = current
    out.extend((r0, c0, rows, c1) for (c0, c1), r0 in previous.items())
    return np.array(sorted(out), dtype=np.int64).reshape(-1, 4)


def scene_from_map(
    yaml_path: str | Path,
    wall_height: float = 2.5,
    ceiling_height: float | None = None,
    lethal: int = 65,
    unknown_is_free: bool = False,
    scene_id: str | None = None,
) -> Scene:
    """A scene whose walls are the map's occupied (and unknown) cells."""
    yaml_path = Path(yaml_path)
    meta = read_map_yaml(yaml_path)
    if abs(meta.origin[2]) > 1e-9:
        raise SceneError(in_file(yaml_path, f"origin yaw {meta.origin[2]} is not supported (rotate the map image)"))
    grid = read_occupancy(meta)
    blocked = grid >= lethal
    if not unknown_is_free:
        blocked |= grid == UNKNOWN
    free = ~blocked
    if not free.any():
        raise SceneError(in_file(yaml_path, "the map has no free cells"))
    rects = merge_cells(blocked)
    res, (ox, oy) = meta.resolution, meta.origin[:2]
    ceiling = float(ceiling_height if ceiling_height is not None else max(wall_height, 2.5))
    boxes = (
        np.column_stack(
            [
                ox + rects[:, 1] * res,
                oy + rects[:, 0] * res,
                ox + rects[:, 3] * res,
                oy + rects[:, 2] * res,
                np.zeros(len(rects)),
                np.full(len(rects), float(wall_height)),
            ]
        )
        if len(rects)
        else np.zeros((0, 6))
    )
    rows, cols = grid.shape
    return Scene(
        scene_id=scene_id or yaml_path.stem,
        bounds=(ox, oy, ox + cols * res, oy + rows * res),
        ceiling_height=ceiling,
        boxes=boxes,
        kinds=np.full(len(boxes), WALL, dtype=np.int8),
        labels=["wall"] * len(boxes),
        source={
            "map_yaml": str(yaml_path),
            "wall_height": float(wall_height),
            "lethal": int(lethal),
            "unknown_is_free": bool(unknown_is_free),
            "mode": meta.mode,
        },
        raster=(float(ox), float(oy), float(res)),
    )


def occupancy_of_scene(scene: Scene, band: tuple[float, float] = (0.0, math.inf)) -> np.ndarray:
    """Rasterise a map scene back onto its native grid: 100 where a box covers the cell, 0 else."""
    from avgen_sim.geometry import Raster, rasterize

    if scene.raster is None:
        raise SceneError(f"scene {scene.scene_id} has no native raster")
    ox, oy, res = scene.raster
    raster = Raster.covering(scene.bounds, res, (ox, oy))
    return np.where(rasterize(scene.blocking_boxes(band), raster), OCCUPIED, FREE).astype(np.int8)
