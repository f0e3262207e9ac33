"""Acoustics: tests that fail when the physics is wrong."""

from __future__ import annotations

import heapq

import numpy as np
import pyroomacoustics as pra
import pytest
from scipy import signal
from scipy.stats import spearmanr

from avgen_sim.acoustics import AcousticConfig, AcousticScene, BRIRModel, Materials
from avgen_sim.episodes import scene_ids
from avgen_sim.errors import SceneError
from avgen_sim.geometry import segments_blocked
from avgen_sim.hrtf import SphericalHead
from avgen_sim.scene import WALL, Room, Scene
from avgen_sim.world import SceneLibrary

FS = 16000
C = 343.0


def shoebox(lx=6.0, ly=4.0, h=2.7, t=0.1) -> Scene:
    walls = np.array(
        [[-t, -t, lx + t, 0, 0, h], [-t, ly, lx + t, ly + t, 0, h], [-t, 0, 0, ly, 0, h], [lx, 0, lx + t, ly, 0, h]]
    )
    return Scene(
        "shoebox",
        (-t, -t, lx + t, ly + t),
        h,
        walls,
        np.full(4, WALL),
        ["wall"] * 4,
        rooms=[Room("room", "room", 0, 0, lx, ly)],
    )


FREE = Scene("free", (-50, -50, 50, 50), 100.0, np.zeros((0, 6)), np.zeros(0), [])


@pytest.fixture(scope="module")
def free_model():
    return BRIRModel(FREE, AcousticConfig(surfaces=False))


def energy_db(x: np.ndarray) -> np.ndarray:
    return 10 * np.log10((np.asarray(x, dtype=np.float64) ** 2).sum(axis=-1))


def test_free_field_inverse_square_law_and_arrival_time(free_model):
    levels = []
    for d in (1.0, 2.0, 4.0, 8.0, 16.0):
        brir = free_model.brir((0.0, 0.0), (d, 0.0), np.pi)  # facing the source: both ears alike
        levels.append(energy_db(brir.data)[0])
        peak = int(np.argmax(np.abs(brir.data[0])))
        assert abs(peak - d / C * FS) <= 1.0, f"{d} m arrives at sample {peak}, expected {d / C * FS:.1f}"
    steps = -np.diff(levels)
    assert np.all(np.abs(steps - 6.02) <= 0.5), steps


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_shoebox_direct_and_first_order_arrivals_match_pyroomacoustics(seed):
    lx, ly, h = 6.0, 4.0, 2.7
    cfg = AcousticConfig(reflection_order=1, materials=Materials.uniform(0.3))
    acoustics = AcousticScene(shoebox(lx, ly, h), cfg)
    rng = np.random.default_rng(seed)
    src = rng.uniform([0.4, 0.4], [lx - 0.4, ly - 0.4])
    lis = rng.uniform([0.4, 0.4], [lx - 0.4, ly - 0.4])
    ours = np.sort(acoustics.arrivals(src, lis).times)
    room = pra.ShoeBox([lx, ly, h], fs=FS, max_order=1, materials=pra.Material(0.3))
    assert room.c == pytest.approx(C)
    room.add_source([src[0], src[1], cfg.source_height])
    room.add_microphone([lis[0], lis[1], cfg.ear_height])
    room.image_source_model()
    images = room.sources[0].images
    theirs = np.sort(np.linalg.norm(images - np.array([[lis[0]], [lis[1]], [cfg.ear_height]]), axis=0) / C)
    assert len(ours) == len(theirs) == 7
    assert np.allclose(ours, theirs, atol=1e-9)


def schroeder_t20(h: np.ndarray) -> float:
    e = (h.astype(np.float64) ** 2).sum(axis=0)
    db = 10 * np.log10(np.cumsum(e[::-1])[::-1] / e.sum() + 1e-30)
    i5, i25 = int(np.argmax(db <= -5)), int(np.argmax(db <= -25))
    t = np.arange(len(db)) / FS
    return -60.0 / np.polyfit(t[i5:i25], db[i5:i25], 1)[0]


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.6])
def test_reverberation_time_follows_eyring(alpha):
    lx, ly, h = 6.0, 4.0, 2.7
    model = BRIRModel(shoebox(lx, ly, h), AcousticConfig(materials=Materials.uniform(alpha), max_seconds=3.0))
    brir = model.brir((1.5, 1.2), (4.2, 2.9), 0.3)
    volume, surface = lx * ly * h, 2 * (lx * ly + lx * h + ly * h)
    eyring = 0.161 * volume / (-surface * np.log(1 - alpha))
    assert schroeder_t20(brir.data) == pytest.approx(eyring, rel=0.15)


def itd(data: np.ndarray) -> float:
    """Interaural time difference [s], right minus left arrival, from the 3-7 kHz band (where the
    head-shadow filter has no phase: the pure ray-traced delays)."""
    band = signal.butter(4, [3000, 7000], btype="band", fs=FS, output="sos")
    x = signal.resample_poly(signal.sosfiltfilt(band, data.astype(np.float64), axis=1), 32, 1, axis=1)
    cc = signal.correlate(x[1], x[0], mode="full")
    return (int(np.argmax(cc)) - (x.shape[1] - 1)) / (FS * 32)


def test_itd_follows_woodworth(free_model):
    head = SphericalHead()
    for az_deg in range(-90, 91, 15):
        az = np.deg2rad(az_deg)
        brir = free_model.brir((3 * np.cos(az), 3 * np.sin(az)), (0.0, 0.0), 0.0)
        woodworth = head.radius / C * (abs(az) + np.sin(abs(az))) * np.sign(az)
        assert abs(itd(brir.data) - woodworth) <= 50e-6, az_deg


def test_ear_facing_the_source_is_louder_above_2khz_and_front_is_equal(free_model):
    high = signal.butter(4, 2000, btype="high", fs=FS, output="sos")
    for az_deg in (30, 60, 90, 120):
        az = np.deg2rad(az_deg)
        data = free_model.brir((3 * np.cos(az), 3 * np.sin(az)), (0.0, 0.0), 0.0).data  # source on the left
        left, right = energy_db(signal.sosfilt(high, data.astype(np.float64), axis=1))
        assert left > right + 3.0, az_deg
    front = free_model.brir((3.0, 0.0), (0.0, 0.0), 0.0).data
    assert np.allclose(front[0], front[1])


def visibility_path_first_point(walls: np.ndarray, source: np.ndarray, listener: np.ndarray) -> np.ndarray:
    """Independent reference: the shortest any-angle path through free space (visibility graph over
    wall corners, Dijkstra); returns the point its first segment from the listener goes to."""
    eps = 0.03
    corners = []
    for x0, y0, x1, y1, *_ in walls:
        corners += [(x0 - eps, y0 - eps), (x0 - eps, y1 + eps), (x1 + eps, y0 - eps), (x1 + eps, y1 + eps)]
    corners = np.array(corners)
    inside = (
        (walls[None, :, 0] < corners[:, None, 0])
        & (corners[:, None, 0] < walls[None, :, 2])
        & (walls[None, :, 1] < corners[:, None, 1])
        & (corners[:, None, 1] < walls[None, :, 3])
    ).any(axis=1)
    pts = np.vstack([listener, source, corners[~inside]])
    n = len(pts)
    a, b = np.triu_indices(n, 1)
    free = ~segments_blocked(pts[a], pts[b], walls)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for i, j in zip(a[free], b[free], strict=True):
        d = float(np.hypot(*(pts[i] - pts[j])))
        adj[i].append((j, d))
        adj[j].append((i, d))
    dist = np.full(n, np.inf)
    prev = np.full(n, -1)
    dist[1] = 0.0  # from the source
    heap = [(0.0, 1)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for v, w in adj[u]:
            if d + w < dist[v]:
                dist[v], prev[v] = d + w, u
                heapq.heappush(heap, (d + w, v))
    return pts[prev[0]]  # the listener's predecessor on the path from the source


@pytest.fixture(scope="module")
def test_scene():
    entry = SceneLibrary().get(scene_ids("test")[0])
    model = BRIRModel(entry.scene)
    goal = entry.graph.num_nodes // 2
    source = entry.graph.positions[goal]
    brirs = [model.brir(source, entry.graph.positions[n], 0.0) for n in range(entry.graph.num_nodes)]
    return entry, goal, source, brirs


def test_every_node_of_a_connected_scene_hears_the_source(test_scene):
    _, _, _, brirs = test_scene
    for brir in brirs:
        assert np.abs(brir.data).max() > 1e-4
        assert np.isfinite(brir.data).all()


def test_level_falls_with_geodesic_distance(test_scene):
    entry, goal, _, brirs = test_scene
    levels = [energy_db(b.data).sum() for b in brirs]
    assert spearmanr(entry.graph.distances_from(goal), levels).correlation <= -0.8
    assert spearmanr([b.arrivals.path_length for b in brirs], levels).correlation <= -0.8


def test_level_falls_with_sound_path_length_across_test_scenes():
    """Beyond one scene: in every test home the level tracks the distance the sound travels.
    Occlusion makes it imperfect (a door in line beats a wall at the same path length), so the
    bar is the median (-0.81 measured when written) and no home below -0.5."""
    library = SceneLibrary()
    rhos = []
    for sid in scene_ids("test"):
        entry = library.get(sid)
        model = BRIRModel(entry.scene)
        source = entry.graph.positions[entry.graph.num_nodes // 3]
        brirs = [model.brir(source, p, 0.0) for p in entry.graph.positions[::2]]
        rhos.append(
            spearmanr([b.arrivals.path_length for b in brirs], [energy_db(b.data).sum() for b in brirs]).correlation
        )
    assert np.median(rhos) <= -0.75 and max(rhos) <= -0.5, np.round(rhos, 2)


def test_around_corners_the_first_strong_arrival_comes_from_the_path_around_the_walls(test_scene):
    entry, _, source, brirs = test_scene
    walls = entry.scene.boxes[entry.scene.kinds == WALL]
    hidden = [(n, b) for n, b in enumerate(brirs) if not b.arrivals.line_of_sight]
    assert len(hidden) > 30
    good = 0
    for n, brir in hidden:
        arr = brir.arrivals
        strong = arr.amplitudes >= 0.3 * arr.amplitudes.max()
        first = int(np.argmin(np.where(strong, arr.times, np.inf)))
        listener = entry.graph.positions[n]
        expected = visibility_path_first_point(walls, source, listener) - listener
        got = arr.directions[first, :2]
        cos = np.dot(got, expected) / np.linalg.norm(got) / np.linalg.norm(expected)
        good += np.degrees(np.arccos(np.clip(cos, -1, 1))) <= 30
    assert good / len(hidden) >= 0.8


def test_same_inputs_give_bit_identical_rirs():
    scene = SceneLibrary().get(scene_ids("val")[0]).scene
    a = BRIRModel(scene).brir((3.0, 2.0), (7.0, 5.0), 0.7).data
    b = BRIRModel(scene).brir((3.0, 2.0), (7.0, 5.0), 0.7).data
    assert a.tobytes() == b.tobytes()


def test_source_or_listener_outside_the_scene_is_refused():
    model = BRIRModel(shoebox())
    with pytest.raises(SceneError, match=r"sound source \(40.00, 2.00\) is outside scene shoebox"):
        model.brir((40.0, 2.0), (1.0, 1.0), 0.0)
    with pytest.raises(SceneError, match=r"listener .* is inside a wall"):
        model.brir((2.0, 2.0), (6.05, 1.0), 0.0)


def test_44k_option_renders_at_that_rate():
    cfg = AcousticConfig(sample_rate=44100, materials=Materials.uniform(0.3))
    room = BRIRModel(shoebox(), cfg).brir((1.0, 1.0), (4.0, 3.0), 0.0)
    assert room.sample_rate == 44100
    assert schroeder_t20(room.data) * FS / 44100 == pytest.approx(room.rt60, rel=0.15)  # the same decay in seconds
    free = BRIRModel(FREE, AcousticConfig(sample_rate=44100, surfaces=False)).brir((0.0, 0.0), (5.0, 0.0), np.pi)
    assert abs(int(np.argmax(np.abs(free.data[0]))) - 5.0 / C * 44100) <= 1.0


def test_coupled_reverb_uses_the_nearest_doors_width():
    """The width of the door nearest a point (the coupled reverb's aperture), in homes with many
    doors of different widths: the vectorised lookup picks the door a door-by-door scan picks."""
    library = SceneLibrary()
    rng = np.random.default_rng(3)
    checked = 0
    for sid in scene_ids("train")[:6]:
        scene = library.get(sid).scene
        acoustics = AcousticScene(scene)
        x0, y0, x1, y1 = scene.bounds
        for xy in rng.uniform([x0, y0], [x1, y1], size=(200, 2)):
            d = [np.hypot(door.centre[0] - xy[0], door.centre[1] - xy[1]) for door in scene.doors]
            assert acoustics._door_width(xy) == scene.doors[int(np.argmin(d))].width
            checked += 1
        assert len({door.width for door in scene.doors}) > 1 or len(scene.doors) < 2
    assert checked == 1200
