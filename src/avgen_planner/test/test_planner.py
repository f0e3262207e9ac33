"""Waypoint planner: indexing, shortest lattice paths (against an independent BFS), masking,
budget / stop / unreachable semantics, replanning, bumps, and closed-loop runs in the simulator."""

from __future__ import annotations

import heapq
import itertools
from collections import deque

import numpy as np
import pytest

from avgen_perception.occupancy import OccupancyMap
from avgen_planner.planner import (
    MOVE_FORWARD,
    NUM_WAYPOINTS,
    STOP,
    STOP_INDEX,
    TURN_LEFT,
    TURN_RIGHT,
    EdgeChecker,
    Lattice,
    PlannerConfig,
    PlanStatus,
    WaypointPlanner,
    navigable_mask,
    segments_free,
    snap_pose,
    waypoint_index,
    waypoint_offset,
    waypoint_position,
    waypoint_positions,
)
from avgen_sim.env import BatchedNavEnv
from avgen_sim.episodes import load_split
from avgen_sim.navgraph import HEADING_YAW
from avgen_sim.world import SceneLibrary

QUARTER = 0.5 * np.pi
STEP = [(1, 0), (0, 1), (-1, 0), (0, -1)]  # lattice direction -> (da, db)


# -- helpers -----------------------------------------------------------------------------------
def blank_map() -> OccupancyMap:
    return OccupancyMap()


def block(m: OccupancyMap, x0: float, y0: float, x1: float, y1: float) -> None:
    """Mark every cell whose centre lies in [x0, x1] x [y0, y1] (odom) as a seen obstacle."""
    r0, c0 = m.world_to_cell(x0, y0)
    r1, c1 = m.world_to_cell(x1, y1)
    m.occupied[r0 : r1 + 1, c0 : c1 + 1] = 1.0
    m.explored[r0 : r1 + 1, c0 : c1 + 1] = 1.0


def random_map(seed: int, density: float = 0.004) -> OccupancyMap:
    """Scattered obstacle cells and short wall pieces around the origin."""
    rng = np.random.default_rng(seed)
    m = blank_map()
    n = m.shape[0]
    cells = rng.random((n, n)) < density
    m.occupied[cells] = 1.0
    m.explored[cells] = 1.0
    for _ in range(25):
        x, y = rng.uniform(-9, 9, size=2)
        if rng.random() < 0.5:
            block(m, x, y, x + rng.uniform(0.5, 4), y)
        else:
            block(m, x, y, x, y + rng.uniform(0.5, 4))
    # some explored free space and some occupied-but-weak cells (below the 0.5 threshold)
    m.explored[150:250, 150:250] = np.maximum(m.explored[150:250, 150:250], 1.0)
    weak = rng.random((n, n)) < 0.01
    m.occupied[weak & (m.occupied < 1)] = 0.25
    return m


def node_xy(anchor, node) -> np.ndarray:
    x, y, yaw = anchor
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([x + c * node[0] - s * node[1], y + s * node[0] + c * node[1]])


def reference_edges(m: OccupancyMap, anchor, radius: int) -> dict:
    """Independent edge test for a quarter-turn anchor on a cell centre: an edge is free when
    every cell of the row / column of cells between its two end cells is free (and in the map)."""
    obstacles = (m.occupied >= 0.5) & (m.explored >= 0.5)
    n = m.shape[0]
    free = {}
    for a in range(-radius, radius + 1):
        for b in range(-radius, radius + 1):
            for da, db in ((1, 0), (0, 1)):
                q = (a + da, b + db)
                if abs(q[0]) > radius or abs(q[1]) > radius:
                    continue
                r0, c0 = (int(v) for v in m.world_to_cell(*node_xy(anchor, (a, b))))
                r1, c1 = (int(v) for v in m.world_to_cell(*node_xy(anchor, q)))
                rows = np.arange(min(r0, r1), max(r0, r1) + 1) if r0 != r1 else np.full(abs(c1 - c0) + 1, r0)
                cols = np.arange(min(c0, c1), max(c0, c1) + 1) if c0 != c1 else np.full(abs(r1 - r0) + 1, c0)
                inside = ((rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)).all()
                ok = bool(inside and not obstacles[rows, cols].any())
                free[((a, b), q)] = free[(q, (a, b))] = ok
    return free


def reference_bfs(free: dict, goal, radius: int) -> dict:
    dist = {goal: 0}
    queue = deque([goal])
    while queue:
        p = queue.popleft()
        for da, db in STEP:
            q = (p[0] + da, p[1] + db)
            if abs(q[0]) <= radius and abs(q[1]) <= radius and q not in dist and free[(p, q)]:
                dist[q] = dist[p] + 1
                queue.append(q)
    return dist


def reference_fewest_actions(free: dict, start, heading: int, goal, radius: int) -> tuple[int, int]:
    """(moves, turns) of the lexicographically cheapest action sequence from (start, heading) to
    ``goal``: Dijkstra over (node, heading) states, moves first, then turns."""
    best = {(start, heading): (0, 0)}
    heap = [((0, 0), start, heading)]
    while heap:
        cost, p, h = heapq.heappop(heap)
        if p == goal:
            return cost
        if best.get((p, h), cost) < cost:
            continue
        q = (p[0] + STEP[h][0], p[1] + STEP[h][1])
        nexts = [((h + 1) % 4, p, (cost[0], cost[1] + 1)), ((h - 1) % 4, p, (cost[0], cost[1] + 1))]
        if abs(q[0]) <= radius and abs(q[1]) <= radius and free[(p, q)]:
            nexts.append((h, q, (cost[0] + 1, cost[1])))
        for h2, p2, c2 in nexts:
            if c2 < best.get((p2, h2), (1 << 30, 0)):
                best[(p2, h2)] = c2
                heapq.heappush(heap, (c2, p2, h2))
    raise AssertionError("unreachable")


def path_turns(path, heading: int) -> int:
    turns = 0
    for p, q in itertools.pairwise(path):
        d = STEP.index((q[0] - p[0], q[1] - p[1]))
        turns += (0, 1, 2, 1)[(d - heading) % 4]
        heading = d
    return turns


def path_cells_free(m: OccupancyMap, path_xy: np.ndarray) -> bool:
    """Every cell the straight pieces of a path cross (sampled every 1 cm) is free."""
    obstacles = m.obstacles()
    for p, q in itertools.pairwise(path_xy):
        t = np.linspace(0, 1, 101)[:, None]
        pts = p + (q - p) * t
        rows, cols = m.world_to_cell(pts[:, 0], pts[:, 1])
        if obstacles[rows, cols].any():
            return False
    return True


def run_waypoint(planner: WaypointPlanner, m: OccupancyMap, pose, world_free=None, limit: int = 50):
    """Drive an idealised agent on the lattice: MOVE_FORWARD moves one grid step unless
    ``world_free(pose)`` says the way is blocked (the agent stays, as the simulator)."""
    actions = []
    for _ in range(limit):
        s = planner.step(m, pose)
        if s.action is not None:
            actions.append(s.action)
            pose = apply(pose, s.action, world_free)
        if s.done:
            return s, pose, actions
    raise AssertionError("the planner never finished")


def apply(pose, action, world_free=None):
    x, y, yaw = pose
    if action == MOVE_FORWARD:
        if world_free is None or world_free(pose):
            return (x + np.cos(yaw), y + np.sin(yaw), yaw)
        return pose
    if action == TURN_LEFT:
        return (x, y, yaw + QUARTER)
    if action == TURN_RIGHT:
        return (x, y, yaw - QUARTER)
    return pose


# -- waypoints ---------------------------------------------------------------------------------
def test_waypoint_indexing_convention():
    assert waypoint_offset(0) == (4, 4)  # row 0 farthest ahead, col 0 farthest left
    assert waypoint_offset(8) == (4, -4)
    assert waypoint_offset(4) == (4, 0)  # straight ahead
    assert waypoint_offset(36) == (0, 4)  # to the left
    assert waypoint_offset(STOP_INDEX) == (0, 0) and STOP_INDEX == 40
    assert waypoint_offset(80) == (-4, -4)
    for i in range(NUM_WAYPOINTS):
        f, left = waypoint_offset(i)
        assert waypoint_index(f, left) == i
        assert i == (4 - f) * 9 + (4 - left)
    assert waypoint_offset(np.int64(5)) == (4, -1)


@pytest.mark.parametrize("bad", [-1, 81, 100, 2.5, "3", None, True])
def test_out_of_range_waypoint_index_raises(bad):
    with pytest.raises(ValueError, match="waypoint index"):
        waypoint_offset(bad)
    with pytest.raises(ValueError, match="waypoint index"):
        WaypointPlanner().set_waypoint(bad, (0.0, 0.0, 0.0))


def test_waypoint_index_rejects_offsets_outside_the_grid():
    with pytest.raises(ValueError, match="offsets"):
        waypoint_index(5, 0)
    with pytest.raises(ValueError, match="offsets"):
        waypoint_index(0, -5)


def test_waypoint_position_follows_the_decision_pose():
    assert np.allclose(waypoint_position(4, (0.0, 0.0, 0.0)), (4.0, 0.0))
    assert np.allclose(waypoint_position(4, (1.0, 2.0, QUARTER)), (1.0, 6.0))  # facing +y
    assert np.allclose(waypoint_position(36, (1.0, 2.0, QUARTER)), (-3.0, 2.0))  # left of +y is -x
    assert np.allclose(waypoint_position(0, (0.0, 0.0, 0.0), grid_size=0.5), (2.0, 2.0))
    assert np.allclose(waypoint_position(STOP_INDEX, (0.3, -0.7, 1.1)), (0.3, -0.7))

    # the batch form (the waypoint oracle's) gives the same values to the last bit
    rng = np.random.default_rng(0)
    for _ in range(200):
        pose = (rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-4, 4))
        idx = rng.permutation(NUM_WAYPOINTS)[: int(rng.integers(1, NUM_WAYPOINTS))]
        want = np.array([waypoint_position(int(i), pose, 0.5) for i in idx])
        assert np.array_equal(waypoint_positions(idx, pose, 0.5), want)
    with pytest.raises(ValueError, match="pose must be three finite numbers"):
        waypoint_positions([1, 2], (0.0, np.nan, 0.0))


def test_pose_snapping_is_relative_to_the_anchor():
    anchor = (0.3, -0.2, 0.4)
    c, s = np.cos(0.4), np.sin(0.4)
    pose = (0.3 + 2 * c - (-1) * s + 0.1, -0.2 + 2 * s + (-1) * c - 0.12, 0.4 + QUARTER + 0.2)  # (2, -1) + drift
    assert snap_pose(anchor, pose) == ((2, -1), 1)
    assert snap_pose(anchor, (0.3, -0.2, 0.4 - np.pi)) == ((0, 0), 2)


# -- paths on the lattice ----------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("yaw", [0.0, QUARTER, np.pi, -QUARTER])
def test_paths_are_shortest_and_never_cross_obstacles(seed, yaw):
    m = random_map(seed)
    anchor = (0.0, 0.0, yaw)
    cfg = PlannerConfig(lattice_radius=6)
    lattice = Lattice(m, anchor, cfg)
    free = reference_edges(m, anchor, 6)
    for (p, q), ok in free.items():
        d = STEP.index((q[0] - p[0], q[1] - p[1]))
        assert lattice.can_move(p, d) == ok, (p, q)
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(12):
        goal = tuple(int(v) for v in rng.integers(-6, 7, size=2))
        ref = reference_bfs(free, goal, 6)
        dist = lattice.distances_to(goal)
        for a in range(-6, 7):
            for b in range(-6, 7):
                assert dist[a + 6, b + 6] == ref.get((a, b), -1)
        for start in [tuple(int(v) for v in rng.integers(-6, 7, size=2)) for _ in range(4)]:
            heading = int(rng.integers(4))
            path = lattice.plan(start, heading, goal)
            if start not in ref:
                assert path is None
                continue
            checked += 1
            assert path[0] == start and path[-1] == goal
            assert len(path) - 1 == ref[start]  # shortest
            # ... and the fewest turns among the shortest (so the fewest actions for its length)
            assert (len(path) - 1, path_turns(path, heading)) == reference_fewest_actions(free, start, heading, goal, 6)
            for p, q in itertools.pairwise(path):
                assert abs(p[0] - q[0]) + abs(p[1] - q[1]) == 1 and free[(p, q)]
            assert path_cells_free(m, np.array([node_xy(anchor, p) for p in path]))
    assert checked > 10


def test_fewest_turns_among_shortest_paths():
    lattice = Lattice(blank_map(), (0.0, 0.0, 0.0))
    path = lattice.plan((0, 0), 0, (4, 4))
    turns = sum(
        (q[0] - p[0], q[1] - p[1]) != (r[0] - q[0], r[1] - q[1])
        for p, q, r in zip(path[:-2], path[1:-1], path[2:], strict=True)
    )
    assert len(path) == 9 and turns == 1
    # Behind-right: turning right first costs 2 turns (10 actions), turning round first 3 (11).
    planner = WaypointPlanner()
    planner.set_waypoint(waypoint_index(-4, -4), (0.0, 0.0, 0.0))  # behind-right: 1 + 4 + 1 + 4 actions
    s, pose, actions = run_waypoint(planner, blank_map(), (0.0, 0.0, 0.0))
    assert s.status is PlanStatus.REACHED and len(actions) == 10
    assert actions.count(MOVE_FORWARD) == 8 and np.allclose(pose[:2], (-4.0, -4.0))


def test_unknown_space_is_traversable_and_weak_cells_are_not_obstacles():
    m = blank_map()
    r, c = m.world_to_cell(2.0, 0.0)
    m.occupied[r, c] = 0.4  # occupied below the threshold
    m.explored[r, c] = 1.0
    m.occupied[m.world_to_cell(3.0, 0.0)] = 1.0  # occupied but never explored: not an obstacle
    lattice = Lattice(m, (0.0, 0.0, 0.0))
    assert lattice.plan((0, 0), 0, (4, 0)) == [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)]


def test_rotated_continuous_lattice_is_blocked_by_walls():
    m = blank_map()
    block(m, 2.0, -10.0, 2.0, 10.0)  # a wall at x = 2
    anchor = (0.23, 0.31, 0.35)  # off-grid and oblique
    lattice = Lattice(m, anchor, PlannerConfig(lattice_radius=6))
    for a in range(-6, 6):
        for b in range(-6, 7):
            p, q = node_xy(anchor, (a, b)), node_xy(anchor, (a + 1, b))
            if (p[0] - 2.0) * (q[0] - 2.0) < 0:  # the edge crosses the wall
                assert not lattice.can_move((a, b), 0)
    goal_xy = node_xy(anchor, (4, 0))
    assert goal_xy[0] > 2.0
    assert lattice.plan((0, 0), 0, (4, 0)) is None  # the wall spans the lattice


@pytest.mark.parametrize("agent_radius", [0.0, 0.1, 0.25])
def test_segment_check_of_a_kept_plan_agrees_with_the_edge_checker(agent_radius):
    """segments_free (a kept plan's check at every step) answers as EdgeChecker.free does:
    obstacles, their dilation, the map's edge and bumps; on oblique and off-grid segments."""
    m = random_map(7, density=0.02)
    cfg = PlannerConfig(agent_radius=agent_radius)
    rng = np.random.default_rng(1)
    # 400 random unit segments (some leave the 40 m map) and axis-aligned runs of a path
    p = rng.uniform(-21.0, 21.0, size=(400, 2))
    angle = rng.uniform(-np.pi, np.pi, size=400)
    q = p + np.column_stack([np.cos(angle), np.sin(angle)])
    path = np.column_stack([np.arange(-6.0, 7.0), np.full(13, 0.4)])
    bumps = np.array([[0.9, 0.4], [-3.5, 0.4], [5.0, 5.0]])
    for a, b, bump in ((p, q, None), (path[:-1], path[1:], None), (path[:-1], path[1:], bumps), (p, q, bumps)):
        extent = np.concatenate([a, b])
        expected = EdgeChecker(m, extent, cfg, bump).free(a, b)
        got = segments_free(m, a, b, cfg, bump)
        assert got.shape == expected.shape
        np.testing.assert_array_equal(got, expected)
    assert 0 < segments_free(m, p, q, cfg).sum() < len(p)  # both answers occur
    outside = segments_free(m, np.array([[19.9, 0.0]]), np.array([[20.9, 0.0]]), cfg)
    assert not outside.any()  # leaving the map is blocked
    bump_on_first = np.array([[0.5 * (path[0, 0] + path[1, 0]), 0.4]])
    assert not segments_free(m, path[:2], path[1:3], cfg, bump_on_first)[0]  # a bump blocks its edge


# -- masks -------------------------------------------------------------------------------------
@pytest.mark.parametrize("density", [0.004, 0.03, 0.08])
def test_reachable_nodes_are_those_the_wavefront_reaches(density):
    """Lattice.reachable (the labelling the mask uses) against distances_to's BFS, on sparse to
    cluttered maps (0.08: walled-in pockets) and oblique anchors."""
    pockets = 0
    for seed in range(3):
        m = random_map(seed, density)
        for yaw in (0.0, 0.3, 1.7):
            lattice = Lattice(m, (0.2, -0.1, yaw), PlannerConfig())
            reach = lattice.reachable()
            np.testing.assert_array_equal(reach, lattice.distances_to((0, 0)) >= 0)
            pockets += int((~reach).any())
    assert pockets > 0  # some nodes were unreachable: the comparison covered both answers


@pytest.mark.parametrize("seed", [3, 4])
def test_navigable_mask_is_lattice_reachability(seed):
    m = random_map(seed, density=0.01)
    kinds = set()
    for pose in [(0.0, 0.0, 0.0), (1.0, -2.0, QUARTER), (-3.0, 2.0, np.pi)]:
        mask = navigable_mask(m, pose)
        assert mask.shape == (81,) and mask.dtype == bool and mask[STOP_INDEX]
        free = reference_edges(m, pose, 10)
        ref = reference_bfs(free, (0, 0), 10)
        lattice = Lattice(m, pose)
        for i in range(NUM_WAYPOINTS):
            node = waypoint_offset(i)
            if i == STOP_INDEX:
                continue
            assert mask[i] == (node in ref)
            assert mask[i] == (lattice.plan((0, 0), 0, node) is not None)
        kinds.update(mask.tolist())
    assert kinds == {True, False}  # the maps do block some waypoints


def test_boxed_in_agent_can_only_stop():
    m = blank_map()
    block(m, -0.5, -0.5, 0.5, -0.5)
    block(m, -0.5, 0.5, 0.5, 0.5)
    block(m, -0.5, -0.5, -0.5, 0.5)
    block(m, 0.5, -0.5, 0.5, 0.5)
    mask = navigable_mask(m, (0.0, 0.0, 0.0))
    assert mask[STOP_INDEX] and mask.sum() == 1
    # ... and the planner answers any other waypoint with UNREACHABLE and a turn (forward is walled)
    planner = WaypointPlanner(PlannerConfig(seed=7))
    seen = set()
    for i in range(30):
        planner.set_waypoint(i if i != STOP_INDEX else 0, (0.0, 0.0, 0.0))
        s = planner.step(m, (0.0, 0.0, 0.0))
        assert s.status is PlanStatus.UNREACHABLE and s.done
        seen.add(s.action)
    assert seen == {TURN_LEFT, TURN_RIGHT}


def test_random_action_is_navigable_and_seeded():
    m = blank_map()
    block(m, 3.5, 3.5, 4.5, 3.5)  # a closed box around (4, 4)
    block(m, 3.5, 4.5, 4.5, 4.5)
    block(m, 3.5, 3.5, 3.5, 4.5)
    block(m, 4.5, 3.5, 4.5, 4.5)

    def sequence(seed):
        planner = WaypointPlanner(PlannerConfig(seed=seed))
        out = []
        for _ in range(40):
            planner.set_waypoint(waypoint_index(4, 4), (0.0, 0.0, 0.0))
            s = planner.step(m, (0.0, 0.0, 0.0))
            assert s.status is PlanStatus.UNREACHABLE and s.action in (MOVE_FORWARD, TURN_LEFT, TURN_RIGHT)
            out.append(s.action)
        return out

    assert sequence(1) == sequence(1)
    assert sequence(1) != sequence(2)
    assert set(sequence(1)) == {MOVE_FORWARD, TURN_LEFT, TURN_RIGHT}  # forward is open here
    planner = WaypointPlanner(PlannerConfig(seed=1))
    planner.set_waypoint(waypoint_index(4, 4), (0.0, 0.0, 0.0))
    a = planner.step(m, (0.0, 0.0, 0.0)).action
    planner.reset(seed=1)
    planner.set_waypoint(waypoint_index(4, 4), (0.0, 0.0, 0.0))
    assert planner.step(m, (0.0, 0.0, 0.0)).action == a


# -- execution semantics -----------------------------------------------------------------------
def test_centre_waypoint_is_stop():
    planner = WaypointPlanner()
    planner.set_waypoint(STOP_INDEX, (1.0, 2.0, 0.3))
    s = planner.step(blank_map(), (1.0, 2.0, 0.3))
    assert s.action == STOP and s.status is PlanStatus.STOP and s.done


def test_straight_waypoint_is_reached_in_four_moves():
    planner = WaypointPlanner()
    goal = planner.set_waypoint(waypoint_index(4, 0), (0.0, 0.0, QUARTER))
    assert np.allclose(goal, (0.0, 4.0))
    s, pose, actions = run_waypoint(planner, blank_map(), (0.0, 0.0, QUARTER))
    assert actions == [MOVE_FORWARD] * 4 and s.status is PlanStatus.REACHED and s.action is None
    assert np.allclose(pose[:2], (0.0, 4.0)) and s.actions_taken == 4


def test_budget_of_ten_actions():
    m = blank_map()
    block(m, 2.0, -6.5, 2.0, 6.5)  # a wall ahead; the detour is longer than 10 actions
    planner = WaypointPlanner()
    planner.set_waypoint(waypoint_index(4, 0), (0.0, 0.0, 0.0))
    s, pose, actions = run_waypoint(planner, m, (0.0, 0.0, 0.0))
    assert s.status is PlanStatus.MAX_ACTIONS and s.action is None and len(actions) == 10
    assert s.actions_taken == 10
    # it was following a shortest detour (around y = +-7: 18 moves), so new decisions finish it
    for _ in range(2):
        planner.set_goal((4.0, 0.0), pose)
        s, pose, more = run_waypoint(planner, m, pose)
        actions += more
        if s.status is PlanStatus.REACHED:
            break
    assert s.status is PlanStatus.REACHED and np.allclose(pose[:2], (4.0, 0.0))
    assert actions.count(MOVE_FORWARD) == 18


def test_replans_when_the_map_blocks_the_path():
    m = blank_map()
    planner = WaypointPlanner()
    planner.set_waypoint(waypoint_index(4, 0), (0.0, 0.0, 0.0))
    s = planner.step(m, (0.0, 0.0, 0.0))
    assert s.action == MOVE_FORWARD and len(s.path) == 5 and planner.replans == 1
    pose = apply((0.0, 0.0, 0.0), s.action)
    s = planner.step(m, pose)
    assert planner.replans == 1  # the path is still open: kept
    pose = apply(pose, s.action)
    block(m, 2.5, -0.2, 3.2, 0.2)  # the map now shows the way blocked between (2, 0) and (4, 0)
    s = planner.step(m, pose)
    assert planner.replans == 2
    assert s.action in (TURN_LEFT, TURN_RIGHT)
    assert len(s.path) - 1 == 4  # (2,0) -> (2,+-1) -> (3,+-1) -> (4,+-1) -> (4,0)
    assert path_cells_free(m, s.path)
    s, pose, _ = run_waypoint(planner, m, pose)
    assert s.status is PlanStatus.REACHED


def test_bumps_block_edges_the_map_cannot_show():
    """A glass wall between (1, 0) and (2, 0): MOVE_FORWARD there leaves the agent in place; the
    planner remembers it and goes around."""

    def world_free(pose):
        x, y, yaw = pose
        return not (abs(x - 1.0) < 1e-6 and abs(y) < 1e-6 and abs(np.cos(yaw) - 1) < 1e-6)

    planner = WaypointPlanner()
    planner.set_waypoint(waypoint_index(4, 0), (0.0, 0.0, 0.0))
    s, pose, actions = run_waypoint(planner, blank_map(), (0.0, 0.0, 0.0), world_free)
    assert s.status is PlanStatus.REACHED and np.allclose(pose[:2], (4.0, 0.0))
    assert len(planner.bumps) == 1 and np.allclose(planner.bumps[0], (1.5, 0.0))
    assert len(actions) == 10  # 1 move, the bump, then the 8-action detour
    lattice = planner.lattice(blank_map())
    assert not lattice.can_move((1, 0), 0) and not lattice.can_move((2, 0), 2)
    planner.reset()
    assert len(planner.bumps) == 0


def test_step_before_a_waypoint_is_an_error():
    with pytest.raises(RuntimeError, match="set_waypoint"):
        WaypointPlanner().step(blank_map(), (0.0, 0.0, 0.0))


# -- closed loop in the simulator --------------------------------------------------------------
@pytest.fixture(scope="module")
def home():
    return SceneLibrary().get("home-v1-00012")


def test_agent_reaches_every_reachable_waypoint_in_the_simulator(home):
    """ "Reachable" waypoint: its position is a node of the scene's navigation graph (the graph
    keeps only its largest component, so every node is reachable from the start). Each such
    waypoint, from three start poses, is reached: the agent ends on that node with REACHED, the
    occupancy map (fresh per waypoint) updated from the rendered depth at every step, within
    ``ceil(oracle_actions / 10) + 3`` decisions of at most 10 actions each (a new decision re-targets
    the same odom point; the 3 spare decisions pay for walls the map did not show yet).
    Of the waypoints the oracle reaches within one 10-action budget, >= 75 % are reached by the
    first decision (measured: 70 of 85 from these deliberately awkward starts; 85 % over 30
    random starts in 10 homes)."""
    graph, renderer = home.graph, home.depth
    cache: dict[tuple[int, int], np.ndarray] = {}

    def depth(node, heading):
        if (node, heading) not in cache:
            cache[(node, heading)] = renderer.render(*graph.positions[node], HEADING_YAW[heading])
        return cache[(node, heading)]

    starts = [(60, 2), (96, 3), (105, 3)]
    m = OccupancyMap()
    planner = WaypointPlanner()
    total = first = in_budget = in_budget_first = 0
    for start, heading0 in starts:
        x0, y0 = graph.positions[start]
        yaw0 = HEADING_YAW[heading0]
        c, s = np.cos(yaw0), np.sin(yaw0)

        def odom(node, heading, x0=x0, y0=y0, yaw0=yaw0, c=c, s=s):
            dx, dy = graph.positions[node] - (x0, y0)
            return (c * dx + s * dy, -s * dx + c * dy, HEADING_YAW[heading] - yaw0)

        for index in range(NUM_WAYPOINTS):
            if index == STOP_INDEX:
                continue
            f, left = waypoint_offset(index)
            target = graph.node_at(x0 + c * f - s * left, y0 + s * f + c * left, tolerance=0.01)
            if target < 0:
                continue
            total += 1
            oracle = int(graph.oracle_actions_to(target)[start, heading0])
            budget = oracle <= 10
            in_budget += budget
            m.reset()
            planner.reset()
            node, heading = start, heading0
            m.update(depth(node, heading), odom(node, heading))
            goal = planner.set_waypoint(index, odom(node, heading))
            for decision in range(-(-oracle // 10) + 3):
                if decision:
                    planner.set_goal(goal, odom(node, heading))
                taken = 0
                while True:
                    step = planner.step(m, odom(node, heading))
                    if step.action is not None:
                        taken += 1
                        n, h, _ = graph.step(np.array(node), np.array(heading), np.array(step.action))
                        node, heading = int(n), int(h)
                        m.update(depth(node, heading), odom(node, heading))
                    if step.done:
                        break
                assert taken <= 10
                assert (step.status is PlanStatus.REACHED) == (node == target)
                if node == target:
                    break
            assert node == target, (start, heading0, index)
            first += decision == 0
            in_budget_first += budget and decision == 0
    assert total > 80
    assert in_budget_first >= 0.75 * in_budget


def test_episode_end_to_end_with_batched_env():
    """Waypoints chosen greedily by geodesic distance among the navigable ones, executed by the
    planner on the env's odometry and depth: the agent reaches the goal and STOP succeeds."""
    library = SceneLibrary()
    episode = load_split("val_unheard")[0]
    env = BatchedNavEnv(library, [episode], num_envs=1, autoreset=False)
    obs = env.reset()
    graph = env.resolved[0].entry.graph
    goal_node = env.resolved[0].goal_node
    x0, y0, yaw0 = env.start_pose[0]
    c, s = np.cos(yaw0), np.sin(yaw0)
    hops = graph.distances_from(goal_node)
    m = OccupancyMap()
    planner = WaypointPlanner()
    m.update(obs["depth"][0], obs["pose"][0])
    stopped = success = False
    for _decision in range(60):
        pose = obs["pose"][0]
        mask = planner.navigable_mask(m, pose)
        at_goal = env.local_node(0) == goal_node
        best, best_hops = None, None
        for i in np.nonzero(mask)[0].tolist():
            if (i == STOP_INDEX) != at_goal:
                continue
            ox, oy = waypoint_position(i, pose)
            node = graph.node_at(x0 + c * ox - s * oy, y0 + s * ox + c * oy, tolerance=0.25)
            if node >= 0 and (best_hops is None or hops[node] < best_hops):
                best, best_hops = i, hops[node]
        planner.set_waypoint(best, pose)
        while True:
            step = planner.step(m, obs["pose"][0])
            if step.action is not None:
                obs, _r, _term, _trunc, infos = env.step(np.array([step.action]))
                if step.action == STOP:
                    stopped, success = True, bool(infos["success"][0])
                else:
                    m.update(obs["depth"][0], obs["pose"][0])
            if step.done:
                break
        if stopped:
            break
    assert stopped and success
    assert env.steps[0] <= 3 * episode.oracle_actions


def test_a_lattice_handed_with_the_waypoint_is_planned_on_only_while_it_holds(monkeypatch):
    m = blank_map()
    block(m, 2.5, -0.2, 3.2, 0.2)  # between (2, 0) and (4, 0)
    built = []
    init = Lattice.__init__
    monkeypatch.setattr(Lattice, "__init__", lambda self, *a, **k: (built.append(1), init(self, *a, **k))[1])
    here = (0.0, 0.0, 0.0)

    def first_step(planner: WaypointPlanner, index: int, lattice: Lattice | None):
        """The first step of a waypoint, and the lattices it built."""
        planner.set_waypoint(index, here, lattice)
        n = len(built)
        return planner.step(m, here), len(built) - n

    planner = WaypointPlanner()
    s, new = first_step(planner, waypoint_index(4, 0), planner.navigable_lattice(m, here))
    assert new == 0 and len(s.path) - 1 == 6 and planner.replans == 1  # around the block, on the handed lattice
    # after a MOVE_FORWARD that did not move, the first step learns a bump: the handed lattice is stale
    planner = WaypointPlanner()
    s, _ = first_step(planner, waypoint_index(1, 0), None)
    assert s.action == MOVE_FORWARD
    s, new = first_step(planner, waypoint_index(2, 0), planner.navigable_lattice(m, here))
    assert len(planner.bumps) == 1 and new == 1
    # a lattice of another pose, or of other settings, is not taken
    _, new = first_step(WaypointPlanner(), waypoint_index(2, 0), Lattice(m, (1.0, 0.0, 0.0)))
    assert new == 1
    _, new = first_step(WaypointPlanner(PlannerConfig(lattice_radius=8)), waypoint_index(2, 0), Lattice(m, here))
    assert new == 1
