"""Occupancy mapping: point cloud geometry, local map vs the scene's truth, global map in odom.

Ground truth is the scene's blocking geometry (boxes intersecting the obstacle band) on the same
cells: ``touch`` = cells any part of which a blocking box covers (what a point-based map can
mark, so every occupied cell should be in it), ``strict`` = cells whose centre is inside a box
(the navigation graph's rule).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from avgen_perception.occupancy import (
    EXPLORED,
    OCCUPIED,
    OccupancyConfig,
    OccupancyMap,
    box_footprints_in_odom,
    depth_to_points,
    ground_truth_occupancy,
    local_map,
)
from avgen_sim.depth import DepthCamera, DepthRenderer
from avgen_sim.geometry import rasterize
from avgen_sim.navgraph import HEADING_YAW
from avgen_sim.scene import FURNITURE, WALL, Scene
from avgen_sim.world import SceneLibrary

CAM = DepthCamera()
CFG = OccupancyConfig()
HOME = "home-v1-00012"


@pytest.fixture(scope="module")
def home():
    return SceneLibrary().get(HOME)


def box_scene(boxes: list[tuple], kinds: list[int] | None = None, ceiling: float = 2.5) -> Scene:
    kinds = kinds or [WALL] * len(boxes)
    return Scene("t", (-20, -20, 20, 20), ceiling, np.array(boxes, dtype=float), np.array(kinds), ["b"] * len(boxes))


def odom_of(map_pose, odom_in_map):
    """Map-frame pose -> pose in an odom frame whose origin is ``odom_in_map`` (as the env)."""
    x0, y0, yaw0 = odom_in_map
    dx, dy = map_pose[0] - x0, map_pose[1] - y0
    c, s = np.cos(yaw0), np.sin(yaw0)
    yaw = (map_pose[2] - yaw0 + np.pi) % (2 * np.pi) - np.pi
    return (c * dx + s * dy, -s * dx + c * dy, yaw)


# -- point cloud -------------------------------------------------------------------------------
def test_points_follow_the_pinhole_model():
    depth = np.full((128, 128), 2.0, dtype=np.float32)
    pts = depth_to_points(depth, CAM)
    assert pts.shape == (3, 128 * 128)
    grid = pts.reshape(3, 128, 128)
    f, cx, cy, h = CAM.focal, CAM.cx, CAM.cy, CAM.sensor_height
    for v, u in [(0, 0), (10, 100), (64, 63), (127, 127)]:
        assert grid[0, v, u] == pytest.approx(2.0)
        assert grid[1, v, u] == pytest.approx(-(u - cx) / f * 2.0, abs=1e-6)  # left positive for u < cx
        assert grid[2, v, u] == pytest.approx(h - (v - cy) / f * 2.0, abs=1e-6)  # up above the floor
    assert grid[1, 0, 0] > 0 and grid[2, 0, 0] > h  # top-left pixel: left of and above the camera


def test_points_of_a_rendered_wall_lie_on_the_wall():
    scene = box_scene([(3.0, -20, 3.2, 20, 0, 2.5)])
    depth = DepthRenderer(scene, CAM).render(0.0, 0.0, 0.0)
    pts = depth_to_points(depth, CAM, max_depth=5.0)
    wall = np.abs(pts[0] - 3.0) < 1e-4
    floor, ceiling = ~wall & (pts[2] < 1.25), ~wall & (pts[2] > 1.25)
    assert wall.sum() > 1000 and floor.sum() > 1000 and ceiling.sum() > 1000
    assert (pts[2, wall] >= -1e-4).all() and (pts[2, wall] <= 2.5 + 1e-4).all()
    assert np.allclose(pts[2, floor], 0.0, atol=1e-4) and np.allclose(pts[2, ceiling], 2.5, atol=1e-4)


def test_invalid_depth_is_dropped():
    depth = np.full((128, 128), 2.0, dtype=np.float32)
    depth[0, :10] = np.nan
    depth[1, :20] = np.inf
    depth[2, :30] = -np.inf
    depth[3, :40] = 0.0
    depth[4, :50] = 7.0  # beyond max_depth
    pts = depth_to_points(depth, CAM, max_depth=5.0)
    assert pts.shape[1] == 128 * 128 - (10 + 20 + 30 + 40 + 50)
    assert np.isfinite(pts).all()


# -- egocentric local map ----------------------------------------------------------------------
def local_cells_in_global(pose, map_: OccupancyMap) -> tuple[np.ndarray, np.ndarray]:
    """Global (row, col) of every local-map cell centre for an agent at ``pose``."""
    n, res = CFG.local_cells, CFG.cell_size
    r = np.arange(n)
    fwd, left = np.meshgrid(((n - 1) - r) * res, (n // 2 - r) * res, indexing="ij")
    x, y, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    return map_.world_to_cell(x + c * fwd - s * left, y + s * fwd + c * left)


def test_local_map_layout_agent_at_the_near_edge_facing_up():
    # A wall 2 m ahead across the view and a pillar 1 m ahead, 1 m to the left.
    scene = box_scene([(2.0, -20, 2.2, 20, 0, 2.5), (0.95, 0.95, 1.05, 1.05, 0, 1.0)], [WALL, FURNITURE])
    lm = OccupancyMap().local_map(DepthRenderer(scene, CAM).render(0.0, 0.0, 0.0))
    assert lm.shape == (2, 31, 31) and lm.dtype == np.float32
    occ = lm[OCCUPIED] > 0
    wall_row = 30 - 20  # forward 2.0 m is row 10 (row 30 = the agent's cell)
    assert occ[wall_row].sum() >= 25  # the wall across the view
    assert occ[wall_row - 1 :: -1].sum() == 0  # nothing beyond the wall: it hides everything
    assert occ[30 - 10, 15 - 10]  # the pillar, forward 1 m (row 20), left 1 m (col 5)
    assert not occ[30 - 10, 15 + 10]  # ... not mirrored to the right
    assert lm[EXPLORED, 30].sum() == 0  # the floor at the agent's feet is below the field of view


def test_local_map_matches_ground_truth_in_the_field_of_view(home):
    """IoU >= 0.9 inside the field of view (cells the view explored), with a one-cell tolerance
    on the misses: TP = occupied cells touching a blocking box, FP = occupied cells that do not,
    FN = explored cells touching a blocking box with no occupied cell within one cell (a box face
    on a cell boundary puts its points in either neighbour). Precision itself must be >= 0.98."""
    graph, renderer = home.graph, home.depth
    m = OccupancyMap()
    touch = ground_truth_occupancy(home.scene, CFG, conservative=True)
    rng = np.random.default_rng(3)
    tp = fp = fn = 0
    for _ in range(30):
        node, heading = int(rng.integers(graph.num_nodes)), int(rng.integers(4))
        pose = (*graph.positions[node], HEADING_YAW[heading])
        lm = m.local_map(renderer.render(*pose))
        pred = lm[OCCUPIED] > 0
        explored = lm[EXPLORED] > 0
        truth = touch[local_cells_in_global(pose, m)]
        near = ndimage.binary_dilation(pred, np.ones((3, 3), dtype=bool))
        tp += int((pred & truth).sum())
        fp += int((pred & ~truth).sum())
        fn += int((truth & explored & ~near).sum())
        assert not (pred & ~explored).any()  # occupied implies explored
    assert tp > 500  # the views did see obstacles
    assert tp / (tp + fp) >= 0.98
    assert tp / (tp + fp + fn) >= 0.9


def test_points_above_the_band_do_not_explore():
    """The ceiling seen above a deep 2 m wardrobe must not mark its cells explored-and-free."""
    wardrobe = (1.5, -0.5, 4.0, 0.5, 0.0, 2.0)  # the ceiling (2.5 m) shows above it up to 2.5 m ahead
    scene = box_scene([wardrobe], [FURNITURE], ceiling=2.5)
    depth = DepthRenderer(scene, CAM).render(0.0, 0.0, 0.0)
    pts = depth_to_points(depth, CAM, max_depth=CFG.max_depth)
    above = (pts[2] > 2.4) & (pts[0] > 1.7) & (pts[0] < 2.3) & (np.abs(pts[1]) < 0.3)
    assert above.sum() > 100  # the camera does see ceiling above the wardrobe
    lm = OccupancyMap().local_map(depth)
    inside = lm[:, 30 - 23 : 30 - 16, 15 - 3 : 15 + 4]  # forward 2.3..1.7 m, left -0.3..0.3 m: inside the box
    assert inside[EXPLORED].sum() == 0
    assert lm[OCCUPIED, 30 - 15, 15 - 4 : 15 + 5].all()  # its front face (forward 1.5 m)


# -- global map --------------------------------------------------------------------------------
def test_grid_frame_odom_origin_is_a_cell_centre():
    m = OccupancyMap()
    row, col = m.world_to_cell(0.0, 0.0)
    assert (int(row), int(col)) == (200, 200)
    assert np.allclose(m.cell_to_world(200, 200), (0.0, 0.0))
    assert np.allclose(m.cell_to_world(*m.world_to_cell(3.0, -2.0)), (3.0, -2.0))  # grid nodes are cell centres
    row, col = m.world_to_cell(1.0, 2.0)
    assert (int(row), int(col)) == (220, 210)  # row = y, col = x


def test_tour_map_matches_ground_truth_of_the_visited_area(home):
    """Follow the oracle through several goals (odom frame = the rotated start pose, as the env):
    occupied-cell precision vs ``touch`` >= 0.95, recall over explored wall cells >= 0.9 and over
    all explored blocking cells >= 0.85."""
    graph, renderer, scene = home.graph, home.depth, home.scene
    start, heading = int(graph.nearest_node(2.0, 2.0)), 1
    odom_in_map = (*graph.positions[start], HEADING_YAW[heading])
    goals = [graph.nearest_node(x, y) for x, y in [(7.0, 8.0), (14.0, 7.0), (14.0, 1.0), (1.0, 7.0)]]
    m = OccupancyMap()
    node = start
    steps = 0
    for goal in goals:
        while True:
            pose = (*graph.positions[node], HEADING_YAW[heading])
            m.update(renderer.render(*pose), odom_of(pose, odom_in_map))
            action = graph.oracle_action(node, heading, goal)
            if action == 0:
                break
            node, heading, _ = (int(v) for v in graph.step(np.array(node), np.array(heading), np.array(action)))
            steps += 1
    assert steps > 40
    occ = m.obstacles()
    explored = m.explored >= 0.5
    touch = ground_truth_occupancy(scene, CFG, odom_in_map, conservative=True)
    strict = ground_truth_occupancy(scene, CFG, odom_in_map)
    walls = rasterize(box_footprints_in_odom(scene.boxes[scene.kinds == WALL], odom_in_map), CFG.raster)
    assert occ.sum() > 1000
    assert (occ & touch).sum() / occ.sum() >= 0.95
    assert (occ & walls & explored).sum() / (walls & explored).sum() >= 0.9
    assert (occ & strict & explored).sum() / (strict & explored).sum() >= 0.85


def test_ground_truth_follows_the_odom_frame():
    scene = box_scene([(2.95, -1.05, 3.05, 1.05, 0, 2.5)])  # a wall 3 m east of the map origin
    m = OccupancyMap()
    east = ground_truth_occupancy(scene, CFG, (0.0, 0.0, 0.0))
    assert east[m.world_to_cell(3.0, 0.5)]
    # odom frame at (1, 0) facing north: the wall is 2 m to the odom frame's right (-y)
    north = ground_truth_occupancy(scene, CFG, (1.0, 0.0, 0.5 * np.pi))
    assert north[m.world_to_cell(0.5, -2.0)] and not north[m.world_to_cell(0.5, 2.0)]
    assert north.sum() == east.sum()
    with pytest.raises(ValueError, match="multiple of 90"):
        ground_truth_occupancy(scene, CFG, (0.0, 0.0, 0.3))


def test_same_wall_from_different_continuous_poses_lands_in_the_same_cells():
    """Maps are in odom: a wall seen from two arbitrary (off-grid, oblique) poses lights up the
    same cells, and only the wall's cells."""
    scene = box_scene([(3.0, -20, 3.2, 20, 0, 2.5)])  # face at x = 3.0: a column of cell centres
    renderer = DepthRenderer(scene, CAM)
    poses = [(0.0, 0.0, 0.0), (0.37, -0.81, 0.3), (0.9, 0.62, -0.45)]
    maps = []
    for pose in poses:
        m = OccupancyMap()
        m.update(renderer.render(*pose), pose)
        maps.append(m)
    col = int(maps[0].world_to_cell(3.0, 0.0)[1])
    cells = []
    for m in maps:
        rows, cols = np.nonzero(m.obstacles())
        assert len(rows) > 20
        assert (cols == col).all()  # only the face's column, whatever the pose
        cells.append(set(rows.tolist()))
    common = cells[0] & cells[1] & cells[2]
    assert len(common) >= 15
    # Where the views overlap they agree: the rows each saw are contiguous runs of the same column.
    for rows in cells:
        assert max(rows) - min(rows) + 1 == len(rows)
    # Fusing all three: the union, and the shared cells stay occupied (1 averaged with 1).
    fused = OccupancyMap()
    for pose in poses:
        fused.update(renderer.render(*pose), pose)
    rows, cols = np.nonzero(fused.obstacles())
    assert set(rows.tolist()) == cells[0] | cells[1] | cells[2] and (cols == col).all()
    assert (fused.occupied[sorted(common), col] == 1.0).all()


def test_quarter_turn_views_are_exact_rotations():
    """Facing north at (0, 0) with a wall 2 m north gives the east-facing map rotated by 90 deg."""
    east = OccupancyMap()
    east.update(DepthRenderer(box_scene([(2.0, -20, 2.2, 20, 0, 2.5)]), CAM).render(0, 0, 0), (0.0, 0.0, 0.0))
    north = OccupancyMap()
    north.update(
        DepthRenderer(box_scene([(-20, 2.0, 20, 2.2, 0, 2.5)]), CAM).render(0, 0, 0.5 * np.pi), (0.0, 0.0, 0.5 * np.pi)
    )
    # rotating the map 90 deg CCW about the odom origin (the centre of cell (200, 200)); row 0 is the
    # smallest y, so a world CCW turn is np.rot90(..., -1) of the array
    # (explored may differ in a handful of cells: floor points exactly on a cell boundary go either way)
    w = slice(150, 251)
    assert east.occupied.sum() > 40
    assert np.array_equal(np.rot90(east.occupied[w, w], -1), north.occupied[w, w])
    assert (np.rot90(east.explored[w, w], -1) != north.explored[w, w]).sum() <= 0.01 * east.explored.sum()
    # and the egocentric crops the network sees agree the same way
    a, b = east.egocentric_crop((0, 0, 0)), north.egocentric_crop((0, 0, 0.5 * np.pi))
    assert np.array_equal(a[OCCUPIED], b[OCCUPIED])
    assert (a[EXPLORED] != b[EXPLORED]).sum() <= 0.01 * a[EXPLORED].sum()


def test_egocentric_crop_convention():
    scene = box_scene([(2.0, -20, 2.2, 20, 0, 2.5), (-20, 1.0, 20, 1.2, 0, 2.5)])  # ahead and left
    m = OccupancyMap()
    renderer = DepthRenderer(scene, CAM)
    for yaw in (0.0, 0.5 * np.pi):  # look ahead, then left: both walls get mapped
        m.update(renderer.render(0.0, 0.0, yaw), (0.0, 0.0, yaw))
    crop = m.egocentric_crop((0.0, 0.0, 0.0), 200)
    assert crop.shape == (2, 200, 200) and crop.dtype == np.float32
    occ = crop[OCCUPIED] > 0.5
    assert occ[100 - 20, 100 - 5 : 100 + 6].all()  # the wall 2 m ahead: above the centre
    assert occ[100 - 15, 100 - 10]  # the left wall (y = 1.0 m): left of the centre, col 90
    assert not occ[100 + 20].any()  # nothing behind
    # The same map seen by an agent at (0, 0) facing west: the "ahead" wall is now behind it and
    # the left wall on its right.
    crop_w = m.egocentric_crop((0.0, 0.0, np.pi), 200)[OCCUPIED] > 0.5
    assert crop_w[100 + 20, 100 - 5 : 100 + 6].all() and crop_w[100 + 15, 100 + 10]
    # Out of the map reads 0; a default crop has the configured size.
    far = m.egocentric_crop((19.0, 19.0, 0.0))
    assert far.shape == (2, CFG.crop_cells, CFG.crop_cells) and far.max() == 0.0


def test_fusion_rule_average_and_max():
    """Averaging (AV-WaN): a box seen, then twice seen gone: 1 -> 0.5 (still an obstacle) ->
    0.25 (free). ``max`` keeps it."""
    with_box = DepthRenderer(box_scene([(1.9, -0.5, 2.1, 0.5, 0, 1.0)], [FURNITURE]), CAM).render(0, 0, 0)
    without = DepthRenderer(box_scene([(9.0, 9.0, 9.1, 9.1, 0, 1.0)], [FURNITURE]), CAM).render(0, 0, 0)
    pose = (0.0, 0.0, 0.0)
    avg, mx = OccupancyMap(), OccupancyMap(OccupancyConfig(fusion="max"))
    cell = avg.world_to_cell(1.9, 0.0)  # the box's front face
    for m in (avg, mx):
        m.update(with_box, pose)
        assert m.occupied[cell] == 1.0 and m.obstacles()[cell]
    avg.update(without, pose)
    mx.update(without, pose)
    assert avg.occupied[cell] == 0.5 and avg.obstacles()[cell]
    avg.update(without, pose)
    assert avg.occupied[cell] == 0.25 and not avg.obstacles()[cell]
    assert mx.occupied[cell] == 1.0
    assert avg.explored[cell] == 1.0


def test_update_is_confined_to_what_was_seen_and_reset_clears(home):
    m = OccupancyMap()
    pose = (*home.graph.positions[10], 0.0)
    m.update(home.depth.render(*pose), pose)
    rows, cols = np.nonzero(m.explored)
    xs, _ys = m.cell_to_world(rows, cols)
    assert (xs >= pose[0] - 0.05).all() and (xs <= pose[0] + CFG.max_depth + 0.05).all()  # in front only
    assert m.updates == 1
    m.reset()
    assert m.occupied.max() == 0.0 and m.explored.max() == 0.0 and m.updates == 0


# -- bad input ---------------------------------------------------------------------------------
def test_wrong_depth_shape_raises_a_clear_error():
    m = OccupancyMap()
    with pytest.raises(ValueError, match=r"shape \(128, 128\).*got \(64, 64\)"):
        m.update(np.ones((64, 64), dtype=np.float32), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="shape"):
        m.update(np.ones((128, 128, 3), dtype=np.float32), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="shape"):
        depth_to_points(np.ones(128 * 128, dtype=np.float32), CAM)
    with pytest.raises(ValueError, match="floating point"):
        m.update(np.ones((128, 128), dtype=np.uint16), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="pose"):
        m.update(np.ones((128, 128), dtype=np.float32), (0.0, np.nan, 0.0))
    with pytest.raises(ValueError, match="pose"):
        m.update(np.ones((128, 128), dtype=np.float32), (0.0, 0.0))
    with pytest.raises(ValueError, match="fusion"):
        OccupancyConfig(fusion="mean")


def test_nan_and_inf_depth_are_ignored_not_fatal(home):
    pose = (*home.graph.positions[5], 0.5 * np.pi)
    clean = home.depth.render(*pose)
    noisy = clean.copy()
    rng = np.random.default_rng(0)
    holes = rng.random(noisy.shape) < 0.3
    noisy[holes] = np.nan
    noisy[rng.random(noisy.shape) < 0.05] = np.inf
    noisy[:3] = -np.inf
    a, b = OccupancyMap(), OccupancyMap()
    a.update(clean, pose)
    b.update(noisy[..., None], pose)  # the env's (H, W, 1) layout is accepted
    assert np.isfinite(b.occupied).all()
    assert b.explored.sum() > 0.5 * a.explored.sum()
    assert not (b.obstacles() & ~a.obstacles()).any()  # holes only remove information
    empty = OccupancyMap()
    empty.update(np.full((128, 128), np.nan, dtype=np.float32), pose)
    assert empty.explored.max() == 0.0


def test_local_map_function_takes_points():
    pts = np.array([[1.0, 2.0, 0.5], [0.0, -0.5, 0.0], [0.5, 0.0, 1.8]])  # columns: 3 points
    lm = local_map(pts, CFG)
    assert lm[OCCUPIED, 30 - 10, 15] == 1.0  # forward 1 m, height 0.5: occupied
    assert lm[EXPLORED, 30 - 20, 15 + 5] == 1.0 and lm[OCCUPIED, 30 - 20, 15 + 5] == 0.0  # floor, right
    assert lm[EXPLORED, 30 - 5, 15] == 0.0  # above the band: ignored


def test_update_marks_the_cells_of_points_in_odom(home):
    """A first update explores exactly the cells of its points at or below the band's top (as
    points_in_odom and world_to_cell compute them) and occupies those inside the band; invalid
    pixels and continuous, oblique poses included."""
    rng = np.random.default_rng(3)
    lo, hi = CFG.obstacle_band
    for k in range(12):
        x, y = home.graph.positions[rng.integers(home.graph.num_nodes)]
        pose = (x + rng.uniform(-0.2, 0.2), y + rng.uniform(-0.2, 0.2), rng.uniform(-np.pi, np.pi))
        depth = home.depth.render(*pose)
        if k % 3 == 0:
            depth[rng.random(depth.shape) < 0.2] = np.nan
            depth[rng.random(depth.shape) < 0.05] = 0.0
        m = OccupancyMap()
        m.update(depth, pose)
        pts = m.points_in_odom(depth, pose)
        low = pts[2] <= hi
        rows, cols = m.world_to_cell(pts[0, low], pts[1, low])
        explored = np.zeros(m.shape, dtype=bool)
        explored[rows, cols] = True
        occupied = np.zeros(m.shape, dtype=bool)
        band = pts[2, low] >= lo
        occupied[rows[band], cols[band]] = True
        np.testing.assert_array_equal(m.explored == 1.0, explored)
        np.testing.assert_array_equal(m.occupied == 1.0, occupied)
        assert occupied.any() and (explored & ~occupied).any()
    fwd, left, up = m.projector.band_points(depth, hi)
    full = m.projector.points(depth)
    np.testing.assert_array_equal(np.stack([fwd, left, up]), full[:, full[2].astype(np.float64) <= hi])
