"""The navigation graph: grid nodes over free space, 4 headings, SoundSpaces action semantics.

Nodes lie on a world-aligned lattice (multiples of ``grid_size``: 1.0 m as Matterport3D, 0.5 m
as Replica). A node exists where a disc of the agent's radius is free of every box that
intersects the obstacle height band; an edge joins 4-neighbours when the agent can slide from one
to the other without touching such a box. Only the largest connected component is kept.

Headings: 0 = +x (east), 1 = +y (north), 2 = -x, 3 = -y; TURN_LEFT adds one (counter-clockwise,
REP-103), TURN_RIGHT subtracts one. MOVE_FORWARD without an edge leaves the agent in place and
counts as a collision.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, shortest_path

from avgen_sim.errors import SceneError
from avgen_sim.geometry import Raster, rasterize
from avgen_sim.scene import Scene

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3
HEADING_VECTORS = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.int64)  # (di_x, di_y)
HEADING_YAW = np.array([0.0, 0.5 * np.pi, np.pi, -0.5 * np.pi])
TURN_BASE = 1 << 20  # oracle cost = moves * TURN_BASE + turns: shortest path first, then fewest turns


@dataclass(frozen=True)
class NavGraphConfig:
    grid_size: float = 1.0
    agent_radius: float = 0.1
    obstacle_band: tuple[float, float] = (0.2, 1.5)  # heights [m] that stop the agent
    raster_resolution: float = 0.025
    all_pairs_limit: int = 4000  # all-pairs geodesics up to this many nodes, per-goal BFS above


class NavGraph:
    """Nodes, edges, geodesic distances and oracle action counts of one scene."""

    def __init__(self, scene: Scene, config: NavGraphConfig | None = None) -> None:
        self.config = cfg = config or NavGraphConfig()
        self.scene_id = scene.scene_id
        self.grid_size = g = float(cfg.grid_size)
        if g <= 0:
            raise SceneError(f"scene {scene.scene_id}: grid size must be positive")

        # Clearance field: distance from every free cell centre to the nearest blocking cell.
        if scene.raster is not None:
            res = min(cfg.raster_resolution, scene.raster[2])
            origin = (scene.raster[0], scene.raster[1])
        else:
            res, origin = cfg.raster_resolution, None
        raster = Raster.covering(scene.bounds, res, origin)
        blocked = rasterize(scene.blocking_boxes(cfg.obstacle_band), raster)
        xs, ys = raster.centres()
        xmin, ymin, xmax, ymax = scene.bounds
        blocked |= (xs[None, :] < xmin) | (xs[None, :] > xmax) | (ys[:, None] < ymin) | (ys[:, None] > ymax)
        padded = np.pad(~blocked, 1, constant_values=False)  # beyond the raster is blocked
        clearance = ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * res
        # A box edge can lie up to half a cell beyond the blocked cell centres, and a query point
        # up to half a cell diagonal from its cell's centre: subtracting res * sqrt(2) makes the
        # field a lower bound of the true distance, so nodes and edges are never too close.
        self._clear = clearance - res * np.sqrt(2.0)
        self._raster = raster

        # Candidate lattice points inside the bounds.
        i0, i1 = int(np.ceil(xmin / g)), int(np.floor(xmax / g))
        j0, j1 = int(np.ceil(ymin / g)), int(np.floor(ymax / g))
        gi, gj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
        lattice = np.stack([gi.ravel(), gj.ravel()], axis=1)
        ok = self._clearance_at(lattice * g) >= cfg.agent_radius
        lattice = lattice[ok]
        if len(lattice) == 0:
            raise SceneError(f"scene {scene.scene_id}: no free space for an agent of radius {cfg.agent_radius} m")

        index = {tuple(p): n for n, p in enumerate(lattice.tolist())}
        neighbors = np.full((len(lattice), 4), -1, dtype=np.int64)
        for h, (di, dj) in enumerate(HEADING_VECTORS):
            target = lattice + np.array([di, dj])
            idx = np.array([index.get((a, b), -1) for a, b in target.tolist()], dtype=np.int64)
            has = idx >= 0
            if has.any():
                src = np.nonzero(has)[0]
                clear = self._segment_clear(lattice[src] * g, lattice[idx[src]] * g)
                neighbors[src[clear], h] = idx[src[clear]]

        # Largest connected component.
        rows = np.repeat(np.arange(len(lattice)), 4)
        cols = neighbors.ravel()
        keep = cols >= 0
        adj = csr_matrix((np.ones(keep.sum()), (rows[keep], cols[keep])), shape=(len(lattice),) * 2)
        _n_comp, labels = connected_components(adj, directed=False)
        main = np.argmax(np.bincount(labels))
        members = np.nonzero(labels == main)[0]
        remap = np.full(len(lattice), -1, dtype=np.int64)
        remap[members] = np.arange(len(members))
        self.lattice = lattice[members]
        self.positions = self.lattice.astype(np.float64) * g
        nb = neighbors[members]
        self.neighbors = np.where(nb >= 0, remap[np.maximum(nb, 0)], -1)
        self.dropped_nodes = int(len(lattice) - len(members))
        self.dropped_positions = lattice[labels != main].astype(np.float64) * g
        self._index = {tuple(p): n for n, p in enumerate(self.lattice.tolist())}
        self._dense: tuple[np.ndarray, np.ndarray] | None = None  # for nodes_at, built on first use
        self._adj = csr_matrix(
            (
                np.ones(int((self.neighbors >= 0).sum())),
                (
                    np.repeat(np.arange(self.num_nodes), 4)[self.neighbors.ravel() >= 0],
                    self.neighbors.ravel()[self.neighbors.ravel() >= 0],
                ),
            ),
            shape=(self.num_nodes,) * 2,
        )
        self._all_pairs: np.ndarray | None = None
        self._bfs_cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._oracle_cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._state_graph_t: csr_matrix | None = None

    # -- geometry helpers ---------------------------------------------------------------------
    def _clearance_at(self, xy: np.ndarray) -> np.ndarray:
        rc = self._raster.cell_of(xy)
        rows, cols = self._raster.shape
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < rows) & (rc[:, 1] >= 0) & (rc[:, 1] < cols)
        out = np.full(len(xy), -np.inf)
        out[inside] = self._clear[rc[inside, 0], rc[inside, 1]]
        return out

    def _segment_clear(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        steps = max(2, int(np.ceil(self.grid_size / (0.5 * self._raster.resolution))) + 1)
        t = np.linspace(0.0, 1.0, steps)
        pts = p[:, None, :] + (q - p)[:, None, :] * t[None, :, None]
        clear = self._clearance_at(pts.reshape(-1, 2)).reshape(len(p), steps)
        return (clear >= self.config.agent_radius).all(axis=1)

    def clearance(self, xy: np.ndarray) -> np.ndarray:
        """Distance [m] from points to the nearest blocking geometry (conservative, raster based)."""
        return self._clearance_at(np.asarray(xy, dtype=np.float64).reshape(-1, 2))

    # -- queries ------------------------------------------------------------------------------
    @property
    def num_nodes(self) -> int:
        return len(self.lattice)

    def node_at(self, x: float, y: float, tolerance: float | None = None) -> int:
        """Node at the lattice point nearest (x, y), or -1 if there is none within tolerance."""
        g = self.grid_size
        key = (int(round(x / g)), int(round(y / g)))
        n = self._index.get(key, -1)
        tol = 0.5 * g if tolerance is None else tolerance
        if n >= 0 and np.hypot(*(self.positions[n] - (x, y))) <= tol + 1e-9:
            return n
        return -1

    def nodes_at(self, xy: np.ndarray) -> np.ndarray:
        """:meth:`node_at` of many points (n, 2) at once, with the default tolerance: (n,) int64."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        g = self.grid_size
        if self._dense is None:  # lattice key -> node, over the lattice's bounding box
            lo = self.lattice.min(axis=0)
            dense = np.full(tuple(self.lattice.max(axis=0) - lo + 1), -1, dtype=np.int64)
            dense[tuple((self.lattice - lo).T)] = np.arange(len(self.lattice))
            self._dense = (lo, dense)
        lo, dense = self._dense
        keys = np.rint(xy / g).astype(np.int64) - lo  # round half to even, as round()
        inside = ((keys >= 0) & (keys < dense.shape)).all(axis=1)
        nodes = np.full(len(xy), -1, dtype=np.int64)
        nodes[inside] = dense[keys[inside, 0], keys[inside, 1]]
        found = nodes >= 0
        p = self.positions[nodes[found]]
        near = np.hypot(p[:, 0] - xy[found, 0], p[:, 1] - xy[found, 1]) <= 0.5 * g + 1e-9
        nodes[np.flatnonzero(found)[~near]] = -1
        return nodes

    def nearest_node(self, x: float, y: float) -> int:
        d = np.hypot(self.positions[:, 0] - x, self.positions[:, 1] - y)
        return int(np.argmin(d))

    def distances_from(self, goal: int) -> np.ndarray:
        """Hop counts from every node to ``goal`` (-1 when unreachable); cached."""
        if self._all_pairs is None and self.num_nodes <= self.config.all_pairs_limit:
            hops = shortest_path(self._adj, method="D", unweighted=True, directed=False)
            self._all_pairs = np.where(np.isfinite(hops), hops, -1).astype(np.int32)
        if self._all_pairs is not None:
            return self._all_pairs[goal]
        if goal in self._bfs_cache:
            self._bfs_cache.move_to_end(goal)
            return self._bfs_cache[goal]
        hops = shortest_path(self._adj, method="D", unweighted=True, directed=False, indices=goal)
        result = np.where(np.isfinite(hops), hops, -1).astype(np.int32)
        self._bfs_cache[goal] = result
        if len(self._bfs_cache) > 512:
            self._bfs_cache.popitem(last=False)
        return result

    def geodesic(self, a: int, b: int) -> float:
        """Geodesic distance [m] between nodes (hop count x grid size); inf when unreachable."""
        hops = int(self.distances_from(b)[a])
        return float("inf") if hops < 0 else hops * self.grid_size

    def shortest_path(self, start: int, goal: int) -> list[int]:
        """Nodes of one geodesically shortest path (the lowest-index neighbour at ties)."""
        hops = self.distances_from(goal)
        if hops[start] < 0:
            raise SceneError(f"scene {self.scene_id}: node {goal} is unreachable from node {start}")
        path = [start]
        while path[-1] != goal:
            here = path[-1]
            path.append(int(next(n for n in self.neighbors[here] if n >= 0 and hops[n] == hops[here] - 1)))
        return path

    def oracle_cost_to(self, goal: int) -> np.ndarray:
        """(N, 4) lexicographic cost ``moves * TURN_BASE + turns`` from (node, heading) to ``goal``
        along a geodesically shortest path with the fewest turns (-1 if unreachable); cached.

        This is what an oracle (shortest-path follower) does: SPL 1 and the fewest actions among
        shortest paths, which is SNA's n*."""
        if goal in self._oracle_cache:
            self._oracle_cache.move_to_end(goal)
            return self._oracle_cache[goal]
        if self._state_graph_t is None:
            n = self.num_nodes
            state = np.arange(n * 4).reshape(n, 4)
            src, hs = np.nonzero(self.neighbors >= 0)
            # Reversed edges: from the state reached to the state that acts.
            move_from = state[self.neighbors[src, hs], hs]
            move_to = state[src, hs]
            turn_from = np.concatenate([state.ravel(), state.ravel()])
            turn_to = np.concatenate([np.roll(state, 1, axis=1).ravel(), np.roll(state, -1, axis=1).ravel()])
            rows = np.concatenate([move_from, turn_from])
            cols = np.concatenate([move_to, turn_to])
            weights = np.concatenate([np.full(len(move_from), float(TURN_BASE)), np.ones(len(turn_from))])
            self._state_graph_t = csr_matrix((weights, (rows, cols)), shape=(n * 4, n * 4))
        cost = dijkstra(self._state_graph_t, directed=True, indices=[goal * 4 + h for h in range(4)], min_only=True)
        result = np.where(np.isfinite(cost), cost, -1).astype(np.int64).reshape(self.num_nodes, 4)
        self._oracle_cache[goal] = result
        if len(self._oracle_cache) > 256:
            self._oracle_cache.popitem(last=False)
        return result

    def oracle_actions_to(self, goal: int) -> np.ndarray:
        """(N, 4) actions (moves + turns, STOP excluded) of the oracle path to ``goal``."""
        cost = self.oracle_cost_to(goal)
        return np.where(cost >= 0, cost // TURN_BASE + cost % TURN_BASE, -1)

    def oracle_action(self, node: int, heading: int, goal: int) -> int:
        """The oracle's next action: STOP at the goal, else the action on the oracle path."""
        if node == goal:
            return STOP
        cost = self.oracle_cost_to(goal)
        here = cost[node, heading]
        nb = self.neighbors[node, heading]
        if nb >= 0 and cost[nb, heading] == here - TURN_BASE:
            return MOVE_FORWARD
        if cost[node, (heading + 1) % 4] == here - 1:
            return TURN_LEFT
        return TURN_RIGHT

    def oracle_action_set(self, node: int, heading: int, goal: int) -> np.ndarray:
        """(4,) bool: every action that keeps to an oracle path (shortest, fewest turns), for
        imitation: where a left and a right turn tie, both are right. STOP exactly at the goal."""
        out = np.zeros(4, dtype=bool)
        if node == goal:
            out[STOP] = True
            return out
        cost = self.oracle_cost_to(goal)
        here = cost[node, heading]
        if here < 0:  # the goal cannot be reached from here: no action is better than another
            out[[MOVE_FORWARD, TURN_LEFT, TURN_RIGHT]] = True
            return out
        nb = self.neighbors[node, heading]
        out[MOVE_FORWARD] = nb >= 0 and cost[nb, heading] == here - TURN_BASE
        out[TURN_LEFT] = cost[node, (heading + 1) % 4] == here - 1
        out[TURN_RIGHT] = cost[node, (heading - 1) % 4] == here - 1
        return out

    def step(self, node: np.ndarray, heading: np.ndarray, action: np.ndarray):
        """Vectorised transition. Returns (node, heading, collided) arrays."""
        node = np.asarray(node)
        heading = np.asarray(heading)
        action = np.asarray(action)
        forward = self.neighbors[node, heading]
        moving = action == MOVE_FORWARD
        collided = moving & (forward < 0)
        new_node = np.where(moving & (forward >= 0), forward, node)
        turn = np.where(action == TURN_LEFT, 1, np.where(action == TURN_RIGHT, -1, 0))
        return new_node, (heading + turn) % 4, collided
