"""Navigation graph: connected, edges only where the agent fits, exact BFS geodesics, actions."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from avgen_sim.errors import SceneError
from avgen_sim.homes import generate_home
from avgen_sim.navgraph import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, NavGraph, NavGraphConfig
from avgen_sim.scene import WALL, Scene

TOL = 0.075  # the clearance field is a 2.5 cm raster, conservative by up to 2 x 2.5 cm x sqrt(2)


def exact_clearance(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Exact distance from points (M, 2) to the nearest box footprint."""
    dx = np.maximum(np.maximum(boxes[None, :, 0] - points[:, None, 0], points[:, None, 0] - boxes[None, :, 2]), 0)
    dy = np.maximum(np.maximum(boxes[None, :, 1] - points[:, None, 1], points[:, None, 1] - boxes[None, :, 3]), 0)
    return np.hypot(dx, dy).min(axis=1)


def segment_clearance(p, q, boxes) -> float:
    t = np.linspace(0, 1, 101)[:, None]
    return float(exact_clearance(p + (q - p) * t, boxes).min())


@pytest.fixture(scope="module", params=[1.0, 0.5], ids=["grid1.0", "grid0.5"])
def graph_and_scene(request):
    scene = generate_home(12)
    return NavGraph(scene, NavGraphConfig(grid_size=request.param)), scene


def bfs(graph: NavGraph, start: int) -> np.ndarray:
    dist = np.full(graph.num_nodes, -1)
    dist[start] = 0
    queue = deque([start])
    while queue:
        n = queue.popleft()
        for m in graph.neighbors[n]:
            if m >= 0 and dist[m] < 0:
                dist[m] = dist[n] + 1
                queue.append(m)
    return dist


def test_graph_is_connected(graph_and_scene):
    graph, _ = graph_and_scene
    assert graph.num_nodes > 50
    assert (bfs(graph, 0) >= 0).all()


def test_edges_are_symmetric_and_on_the_lattice(graph_and_scene):
    graph, _ = graph_and_scene
    for n in range(graph.num_nodes):
        for h in range(4):
            m = graph.neighbors[n, h]
            if m >= 0:
                assert graph.neighbors[m, (h + 2) % 4] == n
                assert np.isclose(np.hypot(*(graph.positions[m] - graph.positions[n])), graph.grid_size)


def test_nodes_and_edges_respect_the_geometry(graph_and_scene):
    graph, scene = graph_and_scene
    r = graph.config.agent_radius
    blocking = scene.blocking_boxes(graph.config.obstacle_band)
    assert (exact_clearance(graph.positions, blocking) >= r - 1e-9).all()
    g = graph.grid_size
    index = {tuple(p): i for i, p in enumerate(graph.lattice.tolist())}
    for n, (i, j) in enumerate(graph.lattice.tolist()):
        for h, (di, dj) in enumerate([(1, 0), (0, 1), (-1, 0), (0, -1)]):
            m = index.get((i + di, j + dj))
            if m is None:
                continue
            c = segment_clearance(graph.positions[n], graph.positions[m], blocking)
            if graph.neighbors[n, h] >= 0:
                assert c >= r - 1e-9, f"edge {n}->{m} passes {c:.3f} m from an obstacle"
            else:
                assert c < r + TOL, f"missing edge {n}->{m} with clearance {c:.3f} m"
    # Lattice points clear of everything are nodes (the home is one connected component).
    lattice_pts = np.array(
        [
            (i * g, j * g)
            for i in range(-2, int(scene.bounds[2] / g) + 2)
            for j in range(-2, int(scene.bounds[3] / g) + 2)
        ]
    )
    xmin, ymin, xmax, ymax = scene.bounds
    inside = (
        (lattice_pts[:, 0] > xmin)
        & (lattice_pts[:, 0] < xmax)
        & (lattice_pts[:, 1] > ymin)
        & (lattice_pts[:, 1] < ymax)
    )
    clear = exact_clearance(lattice_pts, blocking) > r + TOL
    for x, y in lattice_pts[inside & clear]:
        assert graph.node_at(x, y, tolerance=1e-6) >= 0 or graph.dropped_nodes > 0


def test_bfs_geodesics_match_an_independent_shortest_path(graph_and_scene):
    graph, _ = graph_and_scene
    rng = np.random.default_rng(0)
    for _ in range(25):
        a, b = (int(v) for v in rng.integers(graph.num_nodes, size=2))
        assert graph.geodesic(a, b) == pytest.approx(bfs(graph, b)[a] * graph.grid_size)
    path = graph.shortest_path(0, graph.num_nodes - 1)
    assert (len(path) - 1) * graph.grid_size == pytest.approx(graph.geodesic(0, graph.num_nodes - 1))


def test_per_goal_bfs_equals_all_pairs():
    scene = generate_home(4)
    big = NavGraph(scene, NavGraphConfig(all_pairs_limit=1))  # force per-goal BFS
    small = NavGraph(scene)
    for goal in (0, 5, small.num_nodes - 1):
        assert np.array_equal(big.distances_from(goal), small.distances_from(goal))


def corridor_scene() -> Scene:
    """A 1 x 5 m corridor along x, walls around, nothing else."""
    walls = np.array(
        [
            [-0.6, -0.6, 4.6, -0.5, 0, 2.5],
            [-0.6, 0.5, 4.6, 0.6, 0, 2.5],
            [-0.6, -0.6, -0.5, 0.6, 0, 2.5],
            [4.5, -0.6, 4.6, 0.6, 0, 2.5],
        ]
    )
    return Scene("corridor", (-0.6, -0.6, 4.6, 0.6), 2.5, walls, np.full(4, WALL), ["wall"] * 4)


def test_soundspaces_action_semantics():
    graph = NavGraph(corridor_scene())
    assert graph.num_nodes == 5
    start = graph.node_at(0, 0)
    node, heading, hit = graph.step(np.array([start]), np.array([0]), np.array([MOVE_FORWARD]))
    assert graph.positions[node[0]].tolist() == [1.0, 0.0] and heading[0] == 0 and not hit[0]
    node, heading, hit = graph.step(node, heading, np.array([TURN_LEFT]))  # now facing +y: a wall
    assert heading[0] == 1
    node2, _heading2, hit2 = graph.step(node, heading, np.array([MOVE_FORWARD]))
    assert node2[0] == node[0] and hit2[0]  # into the wall: stays, collision
    _, heading3, _ = graph.step(node, heading, np.array([TURN_RIGHT]))
    assert heading3[0] == 0
    _, _, hit4 = graph.step(node, heading, np.array([STOP]))
    assert not hit4[0]


def test_oracle_action_count_includes_turns():
    graph = NavGraph(corridor_scene())
    goal = graph.node_at(4, 0)
    start = graph.node_at(0, 0)
    actions = graph.oracle_actions_to(goal)
    assert actions[start, 0] == 4  # four moves facing the goal
    assert actions[start, 2] == 6  # turn around (2) + 4 moves
    assert actions[start, 1] == 5


def test_no_free_space_is_a_clear_error():
    solid = Scene("solid", (0, 0, 3, 3), 2.5, np.array([[0, 0, 3, 3, 0, 2.5]]), np.array([WALL]), ["wall"])
    with pytest.raises(SceneError, match="no free space"):
        NavGraph(solid)


def test_nodes_at_is_node_at_for_many_points(graph_and_scene):
    """The batch lookup of the waypoint oracle: the same node (or -1) as node_at, on lattice
    points, half a cell off them (the tolerance's edge), and anywhere in and beyond the bounds."""
    graph, _scene = graph_and_scene
    rng = np.random.default_rng(1)
    lo, hi = graph.positions.min(axis=0) - 2.0, graph.positions.max(axis=0) + 2.0
    xy = rng.uniform(lo, hi, size=(3000, 2))
    nodes = graph.positions[rng.integers(graph.num_nodes, size=1500)]
    xy[:1500] = nodes + rng.choice([-0.5, -0.25, 0.0, 0.25, 0.5], size=(1500, 2)) * graph.grid_size
    want = np.array([graph.node_at(x, y) for x, y in xy])
    assert np.array_equal(graph.nodes_at(xy), want)
    assert (want >= 0).sum() > 1000 and (want < 0).sum() > 300  # both outcomes are exercised
    assert graph.nodes_at(np.zeros((0, 2))).shape == (0,)
