"""The compiled kernels against the NumPy reference path (:mod:`avgen_sim.kernels`).

Slab tests, segment blocking, depth images, occupancy grids and the planner's lattices, masks and
plans must agree exactly: the kernels do the same IEEE operations in the same order. BRIRs and
steady-state audio agree within 1e-6 of their peak: there the kernels call libm's transcendental
functions, sum in order and use scipy's FFT where the reference calls NumPy's, which may round the
last bit differently on some processors. A 2-update training run takes the same actions on both
paths (src/avgen_policy/test/test_policy_kernels.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from avgen_common.config import ConfigError
from avgen_perception.occupancy import OccupancyConfig, OccupancyMap
from avgen_sim import kernels
from avgen_sim.acoustics import BRIRModel
from avgen_sim.audio import AudioRenderer
from avgen_sim.episodes import scene_ids
from avgen_sim.errors import SceneError
from avgen_sim.geometry import ray_box_intervals, segments_blocked
from avgen_sim.sounds import harmonic_partials, random_source
from avgen_sim.world import SceneLibrary

MAPS = Path(__file__).resolve().parents[2] / "shared" / "maps"
HOMES = scene_ids("train")[:6] + scene_ids("val")[:3] + scene_ids("test")[:3]


def both(fn, *args):
    """fn(*args) on the compiled kernels, then on the reference path."""
    try:
        kernels.select("compiled")
        a = fn(*args)
        kernels.select("reference")
        b = fn(*args)
    finally:
        kernels.select(None)
    return a, b


@pytest.fixture(scope="module")
def library() -> SceneLibrary:
    return SceneLibrary()


@pytest.fixture(autouse=True)
def _kernels_follow_the_environment_after_each_test():
    """A failing test must not leave its path selected for the tests after it on this worker."""
    yield
    kernels.select(None)


def random_poses(entry, rng, n: int) -> np.ndarray:
    """(n, 3) poses near navigable nodes, a fifth of them facing an axis (rays parallel to walls)."""
    nodes = entry.graph.positions[rng.integers(len(entry.graph.positions), size=n)]
    xy = nodes + rng.uniform(-0.3, 0.3, size=(n, 2))
    yaw = rng.uniform(-np.pi, np.pi, size=n)
    axis = rng.random(n) < 0.2
    yaw[axis] = rng.integers(4, size=int(axis.sum())) * np.pi / 2
    return np.column_stack([xy, yaw])


def test_numba_is_installed_and_the_kernels_are_the_default(monkeypatch):
    monkeypatch.delenv(kernels.ENV_VAR, raising=False)
    assert kernels.select(None) == "compiled"
    monkeypatch.setenv(kernels.ENV_VAR, "reference")
    assert kernels.mode() == "reference"
    monkeypatch.setenv(kernels.ENV_VAR, "fast")
    with pytest.raises(ConfigError, match="AVGEN_KERNELS: kernels must be one of compiled, reference, not 'fast'"):
        kernels.mode()
    with pytest.raises(ConfigError, match="kernels must be one of"):
        kernels.select("numba")
    monkeypatch.delenv(kernels.ENV_VAR)
    assert set(kernels.warm_up()) >= {"avgen_sim.geometry", "avgen_sim.depth", "avgen_sim.hrtf"}


def test_slab_tests_and_segments_agree_exactly():
    rng = np.random.default_rng(0)
    lo = rng.uniform(-5, 5, size=(60, 2))
    boxes = np.column_stack([lo, lo + rng.uniform(0.05, 3, size=(60, 2))])[:, [0, 1, 2, 3]]
    origins = rng.uniform(-6, 6, size=(3000, 2))
    dirs = rng.normal(size=(3000, 2))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dirs[:300, 0] = 0.0  # parallel to y, and within 1e-12 of parallel to x
    dirs[300:600, 1] = 1e-13
    origins[600:700] = boxes[rng.integers(60, size=100), :2]  # on a box edge
    (a0, a1), (b0, b1) = both(ray_box_intervals, origins, dirs, boxes)
    assert np.array_equal(a0, b0) and np.array_equal(a1, b1)
    (c0, c1), (d0, d1) = both(ray_box_intervals, origins[0], dirs, boxes)  # one origin for every ray
    assert np.array_equal(c0, d0) and np.array_equal(c1, d1)
    ends = origins + dirs * rng.uniform(0, 6, size=(3000, 1))
    ends[700:750] = origins[700:750]  # zero-length segments
    got, want = both(segments_blocked, origins, ends, boxes)
    assert got.dtype == want.dtype == bool and np.array_equal(got, want)
    assert 0.2 < want.mean() < 0.95  # both outcomes are exercised
    got, want = both(segments_blocked, origins[:1], ends, boxes)  # one start, many ends (goal_in_sight's use)
    assert got.shape == want.shape == (3000,) and np.array_equal(got, want)
    kernels.select("compiled")
    with pytest.raises(ValueError, match="3 origins for 5 rays"):
        ray_box_intervals(origins[:3], dirs[:5], boxes)


def test_depth_images_agree_exactly_in_homes_and_real_maps(library):
    rng = np.random.default_rng(1)
    scenes = list(HOMES)
    if MAPS.is_dir():
        scenes += [str(MAPS / "tb3_sandbox.yaml"), str(MAPS / "warehouse.yaml")]
    count = 0
    for sid in scenes:
        entry = library.get(sid)
        for x, y, yaw in random_poses(entry, rng, 100):
            got, want = both(entry.depth.render, x, y, yaw)
            assert got.dtype == np.float32 and got.shape == want.shape
            assert np.array_equal(got, want, equal_nan=True), f"{sid} at ({x:.3f}, {y:.3f}, {yaw:.4f})"
            count += 1
    assert count >= 1200


@pytest.mark.parametrize(("fusion", "stride", "cells"), [("average", 1, 400), ("max", 1, 400), ("average", 2, 60)])
def test_occupancy_grids_agree_exactly(library, fusion, stride, cells):
    """Both fusions, every pixel or every other one, and a grid small enough that views fall off it."""
    rng = np.random.default_rng(2)
    for sid in HOMES[:6]:
        entry = library.get(sid)
        cfg = OccupancyConfig(fusion=fusion, pixel_stride=stride, global_cells=cells)
        maps = {m: OccupancyMap(cfg) for m in kernels.MODES}
        origin = entry.graph.positions[0]
        for i, (x, y, yaw) in enumerate(random_poses(entry, rng, 60)):
            depth = entry.depth.render(x, y, yaw)
            if i % 5 == 0:  # invalid pixels: NaN, no return, too close
                depth[rng.integers(128, size=40), rng.integers(128, size=40)] = [np.nan, np.inf, -np.inf, 0.0] * 10
            pose = (x - origin[0], y - origin[1], yaw)
            image = depth[..., None] if i % 7 == 3 else depth.astype(np.float64) if i % 7 == 5 else depth
            for mode, grid in maps.items():
                kernels.select(mode)
                grid.update(image, pose)
        kernels.select(None)
        a, b = maps["compiled"], maps["reference"]
        assert a.updates == b.updates == 60
        assert np.array_equal(a.grid, b.grid), sid
        assert (a.explored > 0).sum() > (500 if cells == 400 else 100)


def test_brirs_and_steady_audio_agree_within_1e6_of_their_peak(library):
    rng = np.random.default_rng(3)
    count = 0
    for sid in HOMES:
        entry = library.get(sid)
        # one model per path: each generates its own reverberant tails (they are cached per model)
        models = {mode: BRIRModel(entry.scene, cache_size=0) for mode in kernels.MODES}
        model = models["reference"]
        nodes = entry.graph.positions
        source = nodes[rng.integers(len(nodes))]
        for x, y, yaw in random_poses(entry, rng, 90):
            listener = nodes[rng.integers(len(nodes))] if count % 3 == 0 else np.array([x, y])
            try:
                kernels.select("reference")
                model.arrivals(source, listener)
            except SceneError:  # a pose inside a wall: both paths refuse it alike
                continue
            kernels.select("compiled")
            got = models["compiled"].brir(source, listener, yaw).data
            kernels.select("reference")
            want = models["reference"].brir(source, listener, yaw).data
            kernels.select(None)
            assert got.dtype == np.float32 and got.shape == want.shape
            peak = float(np.abs(want).max())
            assert np.abs(got.astype(np.float64) - want).max() <= 1e-6 * peak, f"{sid} {listener} {yaw}"
            count += 1
    assert count >= 1000
    # the steady-state render (FFT of the folded BRIR, product, inverse FFT) on both paths
    entry = library.get(HOMES[0])

    class Resolved:  # what begin_episode reads of a resolved episode
        pass

    resolved = Resolved()
    resolved.entry = entry
    sound = AudioRenderer().bank.ids()[0]
    resolved.episode = type("Ep", (), {"goal": entry.graph.positions[3], "sound_id": sound})()
    renderers = {mode: AudioRenderer(brir_cache=0, audio_cache=0) for mode in kernels.MODES}  # nothing shared
    for _x, _y, yaw in random_poses(entry, rng, 40):
        listener = entry.graph.positions[rng.integers(len(entry.graph.positions))]
        heard = {}
        for mode, renderer in renderers.items():
            kernels.select(mode)
            renderer.begin_episode(0, resolved)
            heard[mode] = renderer.heard(0, listener, yaw, 0)
        got, want = heard["compiled"], heard["reference"]
        assert np.abs(got.astype(np.float64) - want).max() <= 1e-6 * float(np.abs(want).max())


def test_generated_training_sounds_agree_within_1e6_of_their_peak():
    """The harmonic tones of augment.generated (a phasor rotation in the kernel, one sine per
    partial and sample in the reference): the same clips up to float32 rounding."""
    tones = 0
    for seed in range(120):
        got, want = both(lambda s=seed: random_source(np.random.default_rng(s)))
        assert got.dtype == want.dtype == np.float32 and got.shape == want.shape
        assert np.abs(got.astype(np.float64) - want).max() <= 1e-6 * float(np.abs(want).max()), seed
    # the partial sums themselves, many partials at a low pitch and a pitch glide across nyq
    rng = np.random.default_rng(5)
    t = np.arange(16000) / 16000
    for f0 in (70.0, 440.0, 1700.0):
        f = f0 * np.exp(rng.uniform(-0.7, 0.7) * t)
        phase = 2 * np.pi * np.cumsum(f) / 16000
        partials = int(7200 // f0)
        amps, offsets = rng.uniform(0.2, 1.0, partials) / np.arange(1, partials + 1), rng.uniform(0, 6.3, partials)
        got, want = both(harmonic_partials, phase, f, 7200.0, amps, offsets)
        assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max()
        tones += 1
    assert tones == 3


def test_lattices_masks_and_plans_agree_exactly(library):
    """Lattice edges (with dilation and bumps), reachability (the navigability mask), wavefront
    distances, fewest-turn tables, plans and kept-plan checks, on maps built from depth."""
    from avgen_planner.planner import Lattice, PlannerConfig, lattice_mask, segments_free

    rng = np.random.default_rng(4)
    scenes = list(HOMES[:6])
    if MAPS.is_dir():
        scenes.append(str(MAPS / "warehouse.yaml"))
    checked = 0
    for sid in scenes:
        entry = library.get(sid)
        grid = OccupancyMap()
        origin = entry.graph.positions[0]
        for i, (x, y, yaw) in enumerate(random_poses(entry, rng, 40)):
            grid.update(entry.depth.render(x, y, yaw), (x - origin[0], y - origin[1], yaw))
            cfg = PlannerConfig(agent_radius=0.15 if i % 2 else 0.0)
            bumps = rng.uniform(-3, 3, size=(3, 2)) if i % 3 == 0 else None
            pose = (x - origin[0], y - origin[1], yaw)
            start = (int(rng.integers(-6, 7)), int(rng.integers(-6, 7)))
            goal = (int(rng.integers(-4, 5)), int(rng.integers(-4, 5)))
            heading = int(rng.integers(4))
            p = rng.uniform(-4, 4, size=(12, 2)) + pose[:2]
            q = p + rng.uniform(-1, 1, size=(12, 2))

            def run(grid=grid, cfg=cfg, bumps=bumps, pose=pose, start=start, goal=goal, heading=heading, p=p, q=q):
                lattice = Lattice(grid, pose, cfg, bumps)
                dist = lattice.distances_to(goal)
                return (
                    lattice.open, lattice_mask(lattice), dist, lattice.distances_to(goal, until=start),
                    lattice.turns_to(dist), lattice.plan(start, heading, goal),
                    segments_free(grid, p, q, cfg, bumps),
                )  # fmt: skip

            got, want = both(run)
            for a, b in zip(got, want, strict=True):
                assert (a == b) if isinstance(b, list) or b is None else np.array_equal(a, b), sid
            checked += 1
    assert checked >= 240


def source_listener_pairs(library, seed: int, per_home: int = 90):
    """(home, its acoustics, one source, a listener) for ``per_home`` listener nodes in every home."""
    from avgen_sim.acoustics import AcousticScene

    rng = np.random.default_rng(seed)
    for sid in HOMES:
        entry = library.get(sid)
        acoustics = AcousticScene(entry.scene)
        nodes = entry.graph.positions
        source = nodes[rng.integers(len(nodes))]
        for _ in range(per_home):
            yield sid, acoustics, source, nodes[rng.integers(len(nodes))]


def test_arrivals_agree_exactly(library):
    """Every discrete arrival (direct or diffracted path, image sources with their wall and leg
    tests) and the reverberant energy, from many listeners in and out of the source's sight."""
    count = 0
    for sid, acoustics, source, listener in source_listener_pairs(library, 6):
        got, want = both(acoustics.arrivals, source, listener)
        for field in ("times", "amplitudes", "directions", "lowpass"):
            assert np.array_equal(getattr(got, field), getattr(want, field)), f"{sid} {listener} {field}"
        assert (got.line_of_sight, got.path_length, got.reverb_energy) == (
            want.line_of_sight,
            want.path_length,
            want.reverb_energy,
        )
        count += 1
    assert count >= 1000


def test_portal_paths_agree_exactly(library):
    """The sound's last bend seen from the listener (non-line-of-sight arrivals), its path length
    and the rooms it crosses, from many listeners to one source per home."""
    count = 0
    for sid, acoustics, source, listener in source_listener_pairs(library, 5):
        got, want = both(acoustics.portal, source, listener)
        assert np.array_equal(got[0], want[0]) and got[1:] == want[1:], f"{sid} {listener}"
        count += 1
    assert count >= 1000


def test_the_kernels_tool_warms_every_module_that_has_kernels():
    """`make setup` compiles what `ros2 run avgen_bringup kernels` imports: a module with kernels
    missing from its list would compile in the first node callback or training step instead."""
    from avgen_bringup.kernels import MODULES

    src = Path(__file__).resolve().parents[1] / "src"
    registering = {
        ".".join(path.relative_to(path.parents[1]).with_suffix("").parts)
        for path in src.glob("*/avgen_*/*.py")
        if "register_warm_up(__name__" in path.read_text()
    }
    assert registering, "no module registers kernels: the scan is broken"
    assert registering <= set(MODULES), sorted(registering - set(MODULES))
