"""Binaural room impulse responses (BRIRs) computed from a scene's geometry, for any source
position and any listener pose.

What reaches the listener, and why this model:

1. **Direct sound or the portal path.** If the line from the source to the listener is free of
   walls, the direct sound arrives at ``d / c`` with amplitude ``1 / d``. Otherwise the sound
   bends around wall edges (door jambs): the shortest any-angle path through free space is
   found on a 16-connected grid (Dijkstra from the source, once per source) and string-pulled
   from the listener's side; its last bend ``p`` (the *portal*) acts as a secondary source. The
   sound arrives from ``p``'s direction after the whole path length, attenuated by a Maekawa
   diffraction loss that grows with the detour ``delta`` (Fresnel number at 1 kHz) and
   low-passed the same way (high frequencies bend less).
2. **Specular reflections** (image sources up to ``reflection_order``, 2 by default) of that
   effective source in the listener's room - the room rectangle of a generated home, or the free
   rectangle around the listener found by ray casting in map scenes - off walls, floor and
   ceiling, with per-surface absorption. First-order wall reflections are kept only where the
   reflection point lies on a real wall (not a door gap) and both legs are unobstructed.
3. **A reverberant tail** in octave bands whose decay follows Eyring's formula for the room's
   volume, surface and per-band absorption (walls, floor, ceiling, furniture), at the diffuse
   level of a room of that room constant; when the source is in another room, at the level of
   the power coming in through the door (room coupling). Deterministic noise per room.
4. **Two ears**: every arrival goes through the head model (:mod:`avgen_sim.hrtf`).

Everything is a pure function of (scene, source, listener pose, config): results are cached, and
computed lazily for the poses an agent visits. The RIR is in linear amplitude re 1 m.
"""

from __future__ import annotations

import functools
import hashlib
from collections import OrderedDict
from dataclasses import dataclass, field
from itertools import product
from typing import TYPE_CHECKING

import numpy as np

from avgen_sim import kernels
from avgen_sim.errors import SceneError
from avgen_sim.geometry import Raster, rasterize, ray_box_intervals, segment_blocked, segments_blocked
from avgen_sim.hrtf import SofaHRTF, SphericalHead, brir_kernel
from avgen_sim.lazy import scipy_signal, scipy_sparse
from avgen_sim.scene import FURNITURE, WALL, Scene

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

BANDS = (125.0, 250.0, 500.0, 1000.0, 2000.0, 4000.0)  # octave bands [Hz]


@functools.lru_cache(maxsize=64)
def _band_filter(band: float, sample_rate: int) -> np.ndarray:
    """Second-order sections of the octave band filter (designing one costs about 1 ms, and every
    room's reverberant tail needs all six)."""
    lo, hi = band / np.sqrt(2), min(band * np.sqrt(2), 0.49 * sample_rate)
    return scipy_signal().butter(2, [lo, hi], btype="band", fs=sample_rate, output="sos")


@dataclass(frozen=True)
class Materials:
    """Absorption coefficients per octave band (BANDS); furniture per m^2 of footprint."""

    wall: tuple[float, ...] = (0.05, 0.06, 0.07, 0.08, 0.09, 0.10)  # painted plasterboard
    floor: tuple[float, ...] = (0.05, 0.08, 0.12, 0.20, 0.30, 0.35)  # wood with rugs
    ceiling: tuple[float, ...] = (0.10, 0.08, 0.06, 0.06, 0.07, 0.08)
    furniture: tuple[float, ...] = (0.20, 0.30, 0.45, 0.55, 0.60, 0.60)  # upholstery, beds, books

    @classmethod
    def uniform(cls, alpha: float) -> Materials:
        a = (alpha,) * len(BANDS)
        return cls(a, a, a, (0.0,) * len(BANDS))


@dataclass(frozen=True)
class AcousticConfig:
    sample_rate: int = 16000
    speed_of_sound: float = 343.0
    source_height: float = 1.5  # SoundSpaces' sounding points and receivers are at 1.5 m
    ear_height: float = 1.5
    reflection_order: int = 2
    surfaces: bool = True  # False: free field (no floor, ceiling or wall reflections, no tail)
    reverb: bool = True
    max_seconds: float = 1.0  # RIR length cap
    min_distance: float = 0.3  # m; closer sources are treated as this close (no 1/0)
    grid_resolution: float = 0.1  # m, portal-path grid
    door_height: float = 2.0
    max_diffraction_loss_db: float = 25.0
    diffraction_lowpass_hz: float = 1500.0
    materials: Materials = field(default_factory=Materials)
    head: SphericalHead = field(default_factory=SphericalHead)
    sofa_path: str | None = None


@dataclass(frozen=True)
class Enclosure:
    """The listener's room as acoustics sees it: a rectangle between floor and ceiling."""

    key: str
    x0: float
    y0: float
    x1: float
    y1: float
    height: float
    absorption: np.ndarray  # (bands,) absorption area A [m^2 sabins]
    surface: float
    volume: float

    @property
    def mean_alpha(self) -> np.ndarray:
        return self.absorption / self.surface

    def rt60(self) -> np.ndarray:
        """Eyring reverberation time per band [s]."""
        return 0.161 * self.volume / (-self.surface * np.log(1.0 - np.clip(self.mean_alpha, 1e-6, 0.999)))

    def room_constant(self) -> float:
        a = float(np.mean(self.mean_alpha[2:5]))  # 500 Hz - 2 kHz
        return self.surface * a / (1.0 - a)


@dataclass
class Arrivals:
    times: np.ndarray  # s
    amplitudes: np.ndarray
    directions: np.ndarray  # (M, 3) world frame, listener -> where the sound comes from
    lowpass: np.ndarray  # (M,) diffraction low-pass weight
    line_of_sight: bool
    path_length: float  # m, direct or portal path (2-D, at source height)
    portal: np.ndarray | None
    enclosure: Enclosure
    reverb_energy: float


DIRECT_WINDOW_S = 0.005  # the direct sound of a BRIR: 1 ms before its first arrival to 5 ms after


@dataclass
class BRIR:
    """A binaural room impulse response and what produced it."""

    data: np.ndarray  # (2, N) float32: left, right
    sample_rate: int
    arrivals: Arrivals

    @property
    def rt60(self) -> float:
        return float(np.mean(self.arrivals.enclosure.rt60()[2:5]))

    def direct_to_reverberant_db(self, window_s: float = DIRECT_WINDOW_S) -> float:
        """Both ears' energy from a fifth of ``window_s`` before the first (geometric) arrival to
        ``window_s`` after it, against the rest, in dB: how much the direct sound stands out."""
        window = int(round(window_s * self.sample_rate))
        first = int(round(float(np.min(self.arrivals.times)) * self.sample_rate))
        data = self.data.astype(np.float64)
        energy = float((data**2).sum())
        direct = float((data[:, max(first - window // 5, 0) : first + window] ** 2).sum())
        return float(10 * np.log10(max(direct, 1e-30) / max(energy - direct, 1e-30)))


class _SourceField:
    def __init__(self, dist: np.ndarray, pred: np.ndarray, cell: int) -> None:
        self.dist, self.pred, self.cell = dist, pred, cell


class AcousticScene:
    """Acoustic view of one scene: walls, the portal-path grid, rooms, reverb tails; cached."""

    def __init__(self, scene: Scene, config: AcousticConfig | None = None) -> None:
        self.scene = scene
        self.config = cfg = config or AcousticConfig()
        walls = scene.boxes[scene.kinds == WALL]
        self.walls = walls[(walls[:, 4] <= 0.05) & (walls[:, 5] >= min(cfg.source_height, cfg.ear_height))]
        self.raster = Raster.covering(scene.bounds, cfg.grid_resolution)
        self.blocked = rasterize(self.walls, self.raster)
        self._graph: csr_matrix | None = None
        self._fields: OrderedDict[tuple, _SourceField] = OrderedDict()
        self._enclosures: dict[tuple, Enclosure] = {}
        self._tails: dict[str, np.ndarray] = {}
        self._room_raster: np.ndarray | None = None
        self._door_centres: np.ndarray | None = None
        self.head = SofaHRTF(cfg.sofa_path, cfg.sample_rate) if cfg.sofa_path else cfg.head
        self._diff_lp = scipy_signal().butter(1, cfg.diffraction_lowpass_hz, fs=cfg.sample_rate)
        self._furniture = scene.boxes[scene.kinds == FURNITURE]

    # -- validity ---------------------------------------------------------------------------
    def check_point(self, xy: np.ndarray, what: str) -> None:
        x, y = float(xy[0]), float(xy[1])
        if not self.scene.inside(x, y):
            raise SceneError(
                f"{what} ({x:.2f}, {y:.2f}) is outside scene {self.scene.scene_id} "
                f"(bounds {tuple(round(v, 2) for v in self.scene.bounds)})"
            )
        w = self.walls
        inside = (w[:, 0] < x) & (x < w[:, 2]) & (w[:, 1] < y) & (y < w[:, 3])
        if inside.any():
            raise SceneError(f"{what} ({x:.2f}, {y:.2f}) is inside a wall of scene {self.scene.scene_id}")

    def line_of_sight(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return ~segments_blocked(np.atleast_2d(a), np.atleast_2d(b), self.walls)

    # -- portal paths -------------------------------------------------------------------------
    def grid_graph(self) -> csr_matrix:
        """The free cells of the scene as a 16-connected graph (edge weights in metres), built on
        first use: every source field is one Dijkstra search of it."""
        if self._graph is None:
            rows, cols = self.raster.shape
            free = ~self.blocked
            # 16-connected moves (half of them; edges are undirected) and the cells each move
            # sweeps, which must be free too (no cutting wall corners).
            moves = {
                (0, 1): [],
                (1, 0): [],
                (1, 1): [(1, 0), (0, 1)],
                (1, -1): [(1, 0), (0, -1)],
                (1, 2): [(0, 1), (1, 1)],
                (2, 1): [(1, 0), (1, 1)],
                (1, -2): [(0, -1), (1, -1)],
                (2, -1): [(1, 0), (1, -1)],
            }
            src, dst, wts = [], [], []
            res = self.raster.resolution
            pad = 2
            fp = np.pad(free, pad, constant_values=False)
            for (dr, dc), swept in moves.items():
                ok = free & fp[pad + dr : pad + dr + rows, pad + dc : pad + dc + cols]
                for mr, mc in swept:
                    ok &= fp[pad + mr : pad + mr + rows, pad + mc : pad + mc + cols]
                a = np.nonzero(ok.ravel())[0]
                src.append(a)
                dst.append(a + dr * cols + dc)
                wts.append(np.full(len(a), res * np.hypot(dr, dc)))
            s, d, w = np.concatenate(src), np.concatenate(dst), np.concatenate(wts)
            self._graph = scipy_sparse().csr_matrix(
                (np.concatenate([w, w]), (np.concatenate([s, d]), np.concatenate([d, s]))), shape=(rows * cols,) * 2
            )
        return self._graph

    def _cell(self, xy: np.ndarray) -> int:
        """Grid cell of a point, or the nearest free cell if that one is blocked."""
        rows, cols = self.raster.shape
        r, c = self.raster.cell_of(np.asarray(xy, dtype=np.float64))
        r, c = int(np.clip(r, 0, rows - 1)), int(np.clip(c, 0, cols - 1))
        if self.blocked[r, c]:
            fr, fc = np.nonzero(~self.blocked[max(0, r - 3) : r + 4, max(0, c - 3) : c + 4])
            if len(fr) == 0:
                raise SceneError(
                    f"point {tuple(np.round(xy, 2))} of scene {self.scene.scene_id} has no free space nearby"
                )
            k = int(np.argmin((fr + max(0, r - 3) - r) ** 2 + (fc + max(0, c - 3) - c) ** 2))
            r, c = int(fr[k] + max(0, r - 3)), int(fc[k] + max(0, c - 3))
        return r * cols + c

    def source_field(self, source_xy: np.ndarray) -> _SourceField:
        key = (round(float(source_xy[0]), 6), round(float(source_xy[1]), 6))
        if key in self._fields:
            self._fields.move_to_end(key)
            return self._fields[key]
        cell = self._cell(source_xy)
        # The grid graph holds every edge both ways, so the directed search is the undirected one
        # (the same distances and predecessors) without scipy's per-call transpose of the graph.
        graph = self.grid_graph()
        dist, pred = scipy_sparse().csgraph.dijkstra(graph, directed=True, indices=cell, return_predecessors=True)
        fld = _SourceField(dist.astype(np.float32), pred.astype(np.int32), cell)
        self._fields[key] = fld
        if len(self._fields) > 8:  # one per episode in flight in this scene
            self._fields.popitem(last=False)
        return fld

    def _cell_centre(self, cells: np.ndarray) -> np.ndarray:
        cols = self.raster.shape[1]
        xs, ys = self.raster.centres()
        return np.column_stack([xs[cells % cols], ys[cells // cols]])

    def _room_ids(self) -> np.ndarray:
        if self._room_raster is None:
            ids = np.full(self.raster.shape, -1, dtype=np.int32)
            for i, room in enumerate(self.scene.rooms):
                inside = rasterize(np.array([[room.x0, room.y0, room.x1, room.y1, 0, 1]]), self.raster)
                ids[inside] = i
            self._room_raster = ids.ravel()
        return self._room_raster

    def portal(self, source_xy: np.ndarray, listener_xy: np.ndarray) -> tuple[np.ndarray, float, int]:
        """Last bend of the shortest path source -> listener seen from the listener, the path
        length from the source to it, and the number of rooms the path enters after the source's
        (1 in scenes without rooms)."""
        fld = self.source_field(source_xy)
        cell = self._cell(listener_xy)
        if not np.isfinite(fld.dist[cell]):
            raise SceneError(
                f"no sound path from {tuple(np.round(source_xy, 2))} to "
                f"{tuple(np.round(listener_xy, 2))} in scene {self.scene.scene_id}"
            )
        if cell == fld.cell:  # the listener in the source's own cell: the sound comes straight from it
            return np.asarray(source_xy, dtype=np.float64).copy(), 0.0, 1
        if kernels.compiled():
            out = np.empty(2)
            (ox, oy), res = self.raster.origin, self.raster.resolution
            k_cell, hops = _portal_kernel(
                fld.pred, fld.cell, cell, self.raster.shape[1], ox, oy, res,
                float(listener_xy[0]), float(listener_xy[1]), float(source_xy[0]), float(source_xy[1]),
                self.walls, self._room_ids(), out,
            )  # fmt: skip
            return out, float(fld.dist[k_cell]) if k_cell >= 0 else 0.0, max(1, hops)
        chain = [cell]
        while chain[-1] != fld.cell and len(chain) < 100000:
            chain.append(int(fld.pred[chain[-1]]))
        pts = self._cell_centre(np.array(chain))
        pts[0] = listener_xy
        pts[-1] = source_xy
        visible = self.line_of_sight(np.broadcast_to(listener_xy, pts.shape), pts)
        first_hidden = int(np.argmin(visible)) if not visible.all() else len(pts)
        k = max(1, first_hidden - 1)
        p = pts[k]
        rooms = self._room_ids()[np.array(chain)]
        rooms = rooms[rooms >= 0]
        hops = int(np.count_nonzero(np.diff(rooms))) if len(rooms) else 0
        return p, float(fld.dist[chain[k]]) if k < len(chain) - 1 else 0.0, max(1, hops)

    # -- enclosures and reverb ----------------------------------------------------------------
    def enclosure(self, xy: np.ndarray) -> Enclosure:
        room = self.scene.room_at(float(xy[0]), float(xy[1]))
        if room is not None:
            key, rect = room.name, (room.x0, room.y0, room.x1, room.y1)
        else:
            dirs = np.array([[1.0, 0], [-1.0, 0], [0, 1.0], [0, -1.0]])
            t0, t1 = ray_box_intervals(np.asarray(xy, dtype=np.float64), dirs, self.walls)
            hit = (t1 >= np.maximum(t0, 0)) & (t0 >= 0)
            d = np.where(hit, t0, np.inf).min(axis=1) if len(self.walls) else np.full(4, np.inf)
            b = self.scene.bounds
            d = np.minimum(d, [b[2] - xy[0], xy[0] - b[0], b[3] - xy[1], xy[1] - b[1]])
            rect = (float(xy[0] - d[1]), float(xy[1] - d[3]), float(xy[0] + d[0]), float(xy[1] + d[2]))
            rect = tuple(round(v, 1) for v in rect)
            key = "rect:" + ",".join(f"{v:.1f}" for v in rect)
        cached = self._enclosures.get((key, rect))
        if cached is not None:
            return cached
        x0, y0, x1, y1 = rect
        w, d_, h = max(x1 - x0, 0.5), max(y1 - y0, 0.5), self.scene.ceiling_height
        m = self.config.materials
        floor = w * d_
        walls = 2 * (w + d_) * h
        f = self._furniture
        inside = (f[:, 0] >= x0 - 0.05) & (f[:, 2] <= x1 + 0.05) & (f[:, 1] >= y0 - 0.05) & (f[:, 3] <= y1 + 0.05)
        furn_area = float(((f[inside, 2] - f[inside, 0]) * (f[inside, 3] - f[inside, 1])).sum())
        absorption = (
            floor * np.array(m.floor)
            + floor * np.array(m.ceiling)
            + walls * np.array(m.wall)
            + furn_area * np.array(m.furniture)
        )
        enc = Enclosure(key, x0, y0, x1, y1, h, absorption, 2 * floor + walls, floor * h)
        self._enclosures[(key, rect)] = enc
        return enc

    def tail_template(self, enc: Enclosure) -> np.ndarray:
        """(2, N) unit-energy reverberant tail of a room: octave-band noise, Eyring decay per band."""
        cached = self._tails.get(enc.key)
        if cached is not None:
            return cached
        fs = self.config.sample_rate
        t60 = enc.rt60()
        n = int(min(self.config.max_seconds, 1.2 * float(t60.max())) * fs) + 1
        seed = int.from_bytes(hashlib.sha256(f"{self.scene.scene_id}/{enc.key}".encode()).digest()[:8], "little")
        rng = np.random.default_rng(seed)
        if kernels.compiled():
            # one draw of all bands' noise is the same stream as the reference's band-by-band draws
            noise = rng.standard_normal((len(BANDS), 2, n + 512))
            sos = np.stack([_band_filter(band, fs) for band in BANDS])
            t = np.arange(n) / fs
            decay = np.stack([np.exp(-6.908 * t / t60_b) for t60_b in t60])
            tail = np.empty((2, n), dtype=np.float32)
            _tail_kernel(noise, sos, decay, tail)
            self._tails[enc.key] = tail
            return tail
        t = np.arange(n) / fs
        tail = np.zeros((2, n))
        for band, t60_b in zip(BANDS, t60, strict=True):
            noise = scipy_signal().sosfilt(_band_filter(band, fs), rng.standard_normal((2, n + 512)), axis=1)[:, 512:]
            noise /= np.sqrt(np.mean(noise**2, axis=1, keepdims=True))
            tail += noise * np.exp(-6.908 * t / t60_b)[None, :]
        tail = (tail / np.sqrt(np.sum(tail**2, axis=1, keepdims=True))).astype(np.float32)
        self._tails[enc.key] = tail
        return tail

    # -- arrivals -----------------------------------------------------------------------------
    def _wall_backed(self, pts: np.ndarray, normal_axis: np.ndarray, outward: np.ndarray) -> np.ndarray:
        """Whether reflection points on a room side are on a wall (not in a door gap)."""
        probe = pts.copy()
        probe[np.arange(len(pts)), normal_axis] += 0.06 * outward
        w = self.walls
        inside = (
            (w[None, :, 0] <= probe[:, None, 0])
            & (probe[:, None, 0] <= w[None, :, 2])
            & (w[None, :, 1] <= probe[:, None, 1])
            & (probe[:, None, 1] <= w[None, :, 3])
        )
        return inside.any(axis=1)

    def arrivals(self, source_xy: np.ndarray, listener_xy: np.ndarray) -> Arrivals:
        cfg = self.config
        source_xy = np.asarray(source_xy, dtype=np.float64)
        listener_xy = np.asarray(listener_xy, dtype=np.float64)
        self.check_point(source_xy, "sound source")
        self.check_point(listener_xy, "listener")
        c = cfg.speed_of_sound
        listener = np.array([listener_xy[0], listener_xy[1], cfg.ear_height])
        src3 = np.array([source_xy[0], source_xy[1], cfg.source_height])
        direct_2d = float(np.hypot(*(source_xy - listener_xy)))
        los = bool(self.line_of_sight(listener_xy, source_xy)[0]) if direct_2d > 1e-9 else True
        if los:
            eff, offset, gain, lp, path_2d, portal = src3, 0.0, 1.0, 0.0, direct_2d, None
        else:
            portal, dist_to_portal, hops = self.portal(source_xy, listener_xy)
            path_2d = dist_to_portal + float(np.hypot(*(portal - listener_xy)))
            delta = max(0.0, path_2d - direct_2d)
            fresnel = 2.0 * delta / (c / 1000.0)
            loss_db = min(cfg.max_diffraction_loss_db, 10 * np.log10(3 + 20 * fresnel) - 10 * np.log10(3))
            eff = np.array([portal[0], portal[1], cfg.source_height])
            offset, gain, lp = dist_to_portal, 10 ** (-loss_db / 20), min(1.0, fresnel / 5.0)
        enc = self.enclosure(listener_xy)
        positions, amps = [eff], [1.0]
        if cfg.surfaces and cfg.reflection_order > 0:
            positions, amps = self._images(eff, listener, enc)
        positions = np.asarray(positions)
        dirs = positions - listener
        dist = offset + np.linalg.norm(dirs, axis=1)
        amplitudes = gain * np.asarray(amps) / np.maximum(dist, cfg.min_distance)
        times = dist / c
        lowpass = np.full(len(times), lp)
        dirs = np.where(np.linalg.norm(dirs, axis=1, keepdims=True) > 1e-9, dirs, np.array([1.0, 0.0, 0.0]))
        reverb = 0.0
        if cfg.surfaces and cfg.reverb:
            source_enc = self.enclosure(source_xy)
            if los and source_enc.key == enc.key:
                reverb = 16 * np.pi / enc.room_constant()  # diffuse field of the source's own room
            elif los:  # seen through a door: the room is excited by what comes in through it
                entry = self._entry_point(source_xy, listener_xy, enc)
                reverb = self._coupled_reverb(entry, float(np.hypot(*(entry - source_xy))), 1.0, 1, source_enc, enc)
            else:
                reverb = self._coupled_reverb(portal, offset, gain, hops, source_enc, enc)
        return Arrivals(times, amplitudes, dirs, lowpass, los, path_2d, portal, enc, float(reverb))

    def _entry_point(self, source_xy: np.ndarray, listener_xy: np.ndarray, enc: Enclosure) -> np.ndarray:
        """Where the straight line from the source enters the listener's room rectangle."""
        d = listener_xy - source_xy
        t0, _ = ray_box_intervals(
            source_xy, (d / max(np.hypot(*d), 1e-9))[None, :], np.array([[enc.x0, enc.y0, enc.x1, enc.y1]])
        )
        t = float(np.clip(t0[0, 0], 0.0, np.hypot(*d)))
        return source_xy + d / max(np.hypot(*d), 1e-9) * t

    def _coupled_reverb(
        self, entry: np.ndarray, dist: float, gain: float, hops: int, source_enc: Enclosure, enc: Enclosure
    ) -> float:
        """Diffuse energy in the listener's room from the power entering through a door: the
        direct (or diffracted) sound at the door plus the reverberant field next door, which has
        itself come through ``hops - 1`` doors, each passing about A_door / R of it."""
        cfg = self.config
        door = self._door_width(entry) * cfg.door_height
        r_source = source_enc.room_constant()
        leak = (1.0 / r_source) * min(1.0, door / r_source) ** (hops - 1)
        power_in = door * (gain**2 / (4 * np.pi * max(dist, cfg.min_distance) ** 2) + leak)
        return 16 * np.pi / enc.room_constant() * power_in

    def _door_width(self, xy: np.ndarray) -> float:
        if not self.scene.doors:
            return 1.0
        if self._door_centres is None:  # once per scene: the Python loop over doors was a tenth of arrivals()
            self._door_centres = np.array([door.centre for door in self.scene.doors], dtype=np.float64)
        c = self._door_centres
        d = np.hypot(c[:, 0] - xy[0], c[:, 1] - xy[1])  # the same values as door by door: argmin the same
        return float(self.scene.doors[int(np.argmin(d))].width)

    def _images(self, src: np.ndarray, listener: np.ndarray, enc: Enclosure):
        """Image sources of ``src`` in the shoebox ``enc`` up to the configured order."""
        tab = _IMAGE_TABLES[self.config.reflection_order]
        m = self.config.materials
        r_wall = np.sqrt(1 - np.mean(m.wall[2:5]))
        r_lo = np.array([r_wall, r_wall, np.sqrt(1 - np.mean(m.floor[2:5]))])
        r_hi = np.array([r_wall, r_wall, np.sqrt(1 - np.mean(m.ceiling[2:5]))])
        lo = np.array([enc.x0, enc.y0, 0.0])
        hi = np.array([enc.x1, enc.y1, enc.height])
        amps = np.prod(r_lo**tab.n_lo * r_hi**tab.n_hi, axis=1)
        if kernels.compiled():
            pos = np.empty(tab.a.shape)
            keep = np.empty(len(pos), dtype=np.bool_)
            _images_kernel(
                tab.a, tab.b_lo, tab.b_hi, tab.first_hi_side, tab.first_lo_side, tab.first, tab.first_axis,
                tab.first_hi, np.asarray(src, dtype=np.float64), np.asarray(listener[:2], dtype=np.float64),
                lo, hi, self.walls, pos, keep,
            )  # fmt: skip
            return pos[keep], amps[keep]
        pos = tab.a * src + tab.b_lo * lo + tab.b_hi * hi
        # A source outside the room (sound coming in through a door) cannot first reflect off the
        # wall it is behind: drop images whose first reflection is on that side.
        margin = 0.15
        beyond_hi = src > hi + margin
        beyond_lo = src < lo - margin
        keep = ~((beyond_hi[None, :] & tab.first_hi_side) | (beyond_lo[None, :] & tab.first_lo_side)).any(axis=1)
        # First-order wall reflections: the reflection point must be on a wall, legs unobstructed.
        first, axis, side_hi = tab.first, tab.first_axis, tab.first_hi
        plane = np.where(side_hi, hi[axis], lo[axis])
        outward = np.where(side_hi, 1.0, -1.0)
        lis = listener[:2]
        img = pos[first, :2]
        r = np.arange(len(first))
        denom = img[r, axis] - lis[axis]
        t = (plane - lis[axis]) / np.where(np.abs(denom) > 1e-12, denom, 1e-12)
        point = lis + (img - lis) * np.clip(t, 0, 1)[:, None]
        backed = self._wall_backed(point, axis, outward)
        inner = point.copy()
        inner[r, axis] -= 0.02 * outward
        both = np.concatenate([np.broadcast_to(src[:2], inner.shape), np.broadcast_to(lis, inner.shape)])
        legs = self.line_of_sight(both, np.concatenate([inner, inner]))
        keep[first] = backed & legs[: len(first)] & legs[len(first) :]
        return pos[keep], amps[keep]


@dataclass(frozen=True)
class _ImageTable:
    """Shoebox image sources as coefficients: per axis, image = a s + b_lo lo + b_hi hi, after
    n_lo reflections off the low side and n_hi off the high side."""

    a: np.ndarray
    b_lo: np.ndarray
    b_hi: np.ndarray
    n_lo: np.ndarray
    n_hi: np.ndarray
    first: np.ndarray  # rows that are first-order wall (x or y) reflections
    first_axis: np.ndarray
    first_hi: np.ndarray
    first_hi_side: np.ndarray  # (M, 3): on that axis the first reflection is off the high side
    first_lo_side: np.ndarray


def _image_table(order: int) -> _ImageTable:
    # per-axis kinds: 0 s, 1 2lo - s, 2 2hi - s, 3 s - 2lo + 2hi (lo then hi), 4 s + 2lo - 2hi (hi then lo)
    a = np.array([1, -1, -1, 1, 1.0])
    b_lo = np.array([0, 2, 0, -2, 2.0])
    b_hi = np.array([0, 0, 2, 2, -2.0])
    n_lo = np.array([0, 1, 0, 1, 1.0])
    n_hi = np.array([0, 0, 1, 1, 1.0])
    kinds = np.array(list(product(range(5), repeat=3)))
    kinds = kinds[(n_lo[kinds] + n_hi[kinds]).sum(axis=1) <= order]
    total = (n_lo[kinds] + n_hi[kinds]).sum(axis=1)
    first = np.nonzero((total == 1) & (kinds[:, 2] == 0))[0]
    first_axis = np.argmax(kinds[first, :2] > 0, axis=1) if len(first) else np.zeros(0, dtype=int)
    first_hi = kinds[first, first_axis] == 2 if len(first) else np.zeros(0, dtype=bool)
    first_hi_side = np.isin(kinds, (2, 4))
    first_lo_side = np.isin(kinds, (1, 3))
    return _ImageTable(
        a[kinds],
        b_lo[kinds],
        b_hi[kinds],
        n_lo[kinds],
        n_hi[kinds],
        first,
        first_axis,
        first_hi,
        first_hi_side,
        first_lo_side,
    )


_IMAGE_TABLES = {order: _image_table(order) for order in range(0, 5)}


@kernels.jit
def _images_kernel(a, b_lo, b_hi, hi_side, lo_side, first, first_axis, first_hi, src, lis, lo, hi, walls, pos, keep):
    """AcousticScene._images' reference per image: its position, the first-reflection side rule
    for a source outside the room, and for first-order wall images the reflection point on a wall
    (not in a door gap) with both legs unobstructed."""
    margin = 0.15
    for m in range(a.shape[0]):
        kept = True
        for ax in range(3):
            pos[m, ax] = a[m, ax] * src[ax] + b_lo[m, ax] * lo[ax] + b_hi[m, ax] * hi[ax]
            if (src[ax] > hi[ax] + margin and hi_side[m, ax]) or (src[ax] < lo[ax] - margin and lo_side[m, ax]):
                kept = False
        keep[m] = kept
    for f in range(first.shape[0]):
        m, ax = first[f], first_axis[f]
        plane = hi[ax] if first_hi[f] else lo[ax]
        outward = 1.0 if first_hi[f] else -1.0
        denom = pos[m, ax] - lis[ax]
        t = (plane - lis[ax]) / (denom if abs(denom) > 1e-12 else 1e-12)
        t = min(max(t, 0.0), 1.0)
        point = np.empty(2)
        for c in range(2):
            point[c] = lis[c] + (pos[m, c] - lis[c]) * t
        probe_x, probe_y = point[0], point[1]
        if ax == 0:
            probe_x += 0.06 * outward
        else:
            probe_y += 0.06 * outward
        backed = False
        for w in range(walls.shape[0]):
            if walls[w, 0] <= probe_x <= walls[w, 2] and walls[w, 1] <= probe_y <= walls[w, 3]:
                backed = True
                break
        point[ax] -= 0.02 * outward
        keep[m] = (
            backed
            and not segment_blocked(src[0], src[1], point[0], point[1], walls)
            and not segment_blocked(lis[0], lis[1], point[0], point[1], walls)
        )


@kernels.jit
def _portal_kernel(pred, source_cell, cell, cols, ox, oy, res, lx, ly, sx, sy, walls, room_ids, out):
    """AcousticScene.portal's reference from the listener's cell on: the predecessor chain to the
    source's cell, its first point hidden from the listener (cell centres; the chain's ends are the
    listener and the source themselves), the point before it (into ``out``) and the rooms entered.
    Returns (the cell whose path length is the answer's, or -1 for the source itself, hops)."""
    chain = np.empty(100000, dtype=np.int64)
    chain[0] = cell
    m = 1
    while chain[m - 1] != source_cell and m < 100000:
        chain[m] = pred[chain[m - 1]]
        m += 1
    first_hidden = m
    for i in range(m):
        if i == m - 1:
            px, py = sx, sy
        elif i == 0:
            px, py = lx, ly
        else:
            px = ox + (chain[i] % cols + 0.5) * res
            py = oy + (chain[i] // cols + 0.5) * res
        if segment_blocked(lx, ly, px, py, walls):
            first_hidden = i
            break
    k = max(1, first_hidden - 1)
    if k == m - 1:
        out[0], out[1] = sx, sy
    else:
        out[0] = ox + (chain[k] % cols + 0.5) * res
        out[1] = oy + (chain[k] // cols + 0.5) * res
    hops = 0
    last = -1
    for i in range(m):
        room = room_ids[chain[i]]
        if room >= 0:
            if last >= 0 and room != last:
                hops += 1
            last = room
    return (chain[k] if k < m - 1 else -1), hops


@kernels.jit
def _tail_kernel(noise, sos, decay, out):
    """AcousticScene.tail_template's reference between its noise draw and its decay envelopes
    (both computed by NumPy as the reference does): per band the octave filter (second-order
    sections, transposed direct form II as scipy.signal.sosfilt runs them; both ears in one loop)
    over 512 + n samples, the first 512 dropped, unit RMS, times the band's decay; the sum per ear
    scaled to unit energy. Sums run in order where NumPy sums pairwise: the last bits may differ."""
    bands, _, total = noise.shape
    n = out.shape[1]
    acc = np.zeros((2, n))
    y = np.empty((2, total))
    for band in range(bands):
        y[:, :] = noise[band]
        for sec in range(sos.shape[1]):
            b0, b1, b2 = sos[band, sec, 0], sos[band, sec, 1], sos[band, sec, 2]
            a1, a2 = sos[band, sec, 4], sos[band, sec, 5]
            z0l = z1l = z0r = z1r = 0.0
            for k in range(total):
                xl, xr = y[0, k], y[1, k]
                vl = b0 * xl + z0l
                vr = b0 * xr + z0r
                z0l = b1 * xl - a1 * vl + z1l
                z0r = b1 * xr - a1 * vr + z1r
                z1l = b2 * xl - a2 * vl
                z1r = b2 * xr - a2 * vr
                y[0, k], y[1, k] = vl, vr
        for e in range(2):
            power = 0.0
            for k in range(512, total):
                power += y[e, k] * y[e, k]
            rms = np.sqrt(power / n)
            for k in range(n):
                acc[e, k] += y[e, 512 + k] / rms * decay[band, k]
    for e in range(2):
        energy = 0.0
        for k in range(n):
            energy += acc[e, k] * acc[e, k]
        norm = np.sqrt(energy)
        for k in range(n):
            out[e, k] = np.float32(acc[e, k] / norm)


def warm_up_kernels() -> None:
    noise = np.ones((1, 2, 520))
    sos = np.zeros((1, 2, 6))
    sos[0, :, [0, 3]] = 1.0
    _tail_kernel(noise, sos, np.ones((1, 8)), np.empty((2, 8), dtype=np.float32))
    pred = np.array([-9999, 0, 1], dtype=np.int32)
    walls = np.array([[5.0, 5.0, 6.0, 6.0, 0.0, 3.0]])
    _portal_kernel(pred, 0, 2, 3, 0.0, 0.0, 0.1, 0.25, 0.05, 0.05, 0.05, walls, np.zeros(3, np.int32), np.empty(2))
    tab = _IMAGE_TABLES[2]
    _images_kernel(
        tab.a, tab.b_lo, tab.b_hi, tab.first_hi_side, tab.first_lo_side, tab.first, tab.first_axis, tab.first_hi,
        np.array([1.0, 1.0, 1.5]), np.array([2.0, 2.0]), np.zeros(3), np.array([4.0, 4.0, 2.5]), walls,
        np.empty(tab.a.shape), np.empty(len(tab.a), dtype=np.bool_),
    )  # fmt: skip


kernels.register_warm_up(__name__, warm_up_kernels)


class BRIRModel:
    """BRIRs of one scene, cached per (source, listener pose)."""

    def __init__(self, scene: Scene, config: AcousticConfig | None = None, cache_size: int = 1024) -> None:
        self.acoustics = AcousticScene(scene, config)
        self.config = self.acoustics.config
        self._cache: OrderedDict[tuple, BRIR] = OrderedDict()
        # Arrivals do not depend on the listener's heading: an agent turning in place reuses them.
        self._arrivals: OrderedDict[tuple, Arrivals] = OrderedDict()
        self.cache_size = cache_size

    def arrivals(self, source_xy, listener_xy) -> Arrivals:
        key = (float(source_xy[0]), float(source_xy[1]), float(listener_xy[0]), float(listener_xy[1]))
        hit = self._arrivals.get(key)
        if hit is not None:
            self._arrivals.move_to_end(key)
            return hit
        arr = self.acoustics.arrivals(np.asarray(source_xy, float), np.asarray(listener_xy, float))
        self._arrivals[key] = arr
        if len(self._arrivals) > 256:  # a few poses: an agent turning in place
            self._arrivals.popitem(last=False)
        return arr

    def brir(self, source_xy, listener_xy, yaw: float) -> BRIR:
        """BRIR for a source at ``source_xy`` (at source height) heard by a listener at
        ``listener_xy`` facing ``yaw`` (REP-103, CCW from +x)."""
        key = (float(source_xy[0]), float(source_xy[1]), float(listener_xy[0]), float(listener_xy[1]), float(yaw))
        hit = self._cache.get(key) if self.cache_size else None
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        arr = self.arrivals(source_xy, listener_xy)
        if kernels.compiled() and isinstance(self.acoustics.head, SphericalHead):
            out = self._brir_compiled(arr, float(yaw))
        else:
            out = self._brir_reference(arr, float(yaw))
        if self.cache_size:
            self._cache[key] = out
            if len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return out

    def _brir_layout(self, arr: Arrivals) -> tuple[int, int, np.ndarray | None, int]:
        """(early part's length, whole length, tail template or None, tail onset sample)."""
        cfg = self.config
        fs = cfg.sample_rate
        max_n = int(cfg.max_seconds * fs)
        first = float(arr.times.min())
        tail, onset = None, 0
        if arr.reverb_energy > 0:
            enc = arr.enclosure
            tail = self.acoustics.tail_template(enc)
            mean_free_path = 4 * enc.volume / enc.surface
            onset = int((first + mean_free_path / cfg.speed_of_sound) * fs)
        # The early part holds every discrete arrival (plus the filters' decay); the tail follows.
        early_n = min(max_n, int(np.ceil(arr.times.max() * fs)) + 256)
        length = min(max_n, max(early_n, onset + tail.shape[1] if tail is not None else early_n))
        return early_n, length, tail, onset

    def _brir_compiled(self, arr: Arrivals, yaw: float) -> BRIR:
        cfg = self.config
        fs = cfg.sample_rate
        head = self.acoustics.head
        early_n, length, tail, onset = self._brir_layout(arr)
        b, a = head.lowpass(fs)
        db, da = self.acoustics._diff_lp
        data = np.empty((2, length), dtype=np.float32)
        if tail is None:
            tail = np.zeros((2, 0), dtype=np.float32)
        brir_kernel(
            arr.times, arr.amplitudes, np.ascontiguousarray(arr.directions, dtype=np.float64),
            np.asarray(arr.lowpass, dtype=np.float64), np.cos(yaw), np.sin(yaw), head.radius / head.speed_of_sound,
            head.alpha_min,
            float(np.deg2rad(head.theta_min_deg)), float(fs), b, a, db, da, early_n, tail, onset,
            float(np.sqrt(arr.reverb_energy)), min(tail.shape[1], max(length - onset, 0), int(0.003 * fs)), data,
        )  # fmt: skip
        return BRIR(data, fs, arr)

    def _brir_reference(self, arr: Arrivals, yaw: float) -> BRIR:
        fs = self.config.sample_rate
        c, s = np.cos(yaw), np.sin(yaw)
        d = arr.directions
        head_dirs = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
        early_n, length, tail, onset = self._brir_layout(arr)
        data = np.zeros((2, length))
        data[:, :early_n] = self.acoustics.head.render(
            arr.times, arr.amplitudes, head_dirs, early_n, fs, arr.lowpass, self.acoustics._diff_lp
        )
        if tail is not None and onset < length:
            seg = tail[:, : length - onset] * np.sqrt(arr.reverb_energy)
            fade = min(seg.shape[1], int(0.003 * fs))
            seg[:, :fade] *= np.linspace(0, 1, fade, endpoint=False)[None, :]
            data[:, onset : onset + seg.shape[1]] += seg
        return BRIR(data.astype(np.float32), fs, arr)
