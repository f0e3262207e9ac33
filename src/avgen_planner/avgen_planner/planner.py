"""AV-WaN waypoint planner: shortest paths on a lattice over the occupancy map, ROS-free.

The policy picks one of 81 waypoints, a 9 x 9 egocentric grid of offsets at the navigation-grid
stride around the agent (index 40, the agent's own cell, means STOP). The planner turns the
waypoint into low-level actions (TURN_LEFT / TURN_RIGHT / MOVE_FORWARD) by a breadth-first search
on a 4-connected lattice laid over the global occupancy map, executing at most ``max_actions``
(10) actions before asking the policy again.

Lattice. Anchored at the *decision pose* (the pose when the waypoint was chosen): node ``(a, b)``
is ``a`` grid steps forward and ``b`` grid steps left of it (``-radius..radius`` each; 21 x 21
nodes by default, so detours beyond the 9 x 9 waypoint window are possible). Lattice directions
are 0 = the decision pose's forward, 1 = its left, 2 = back, 3 = right (TURN_LEFT adds one, as
the simulator's headings). The current continuous pose is snapped to the nearest node and the
nearest quarter turn relative to the anchor, so odometry drift of a real robot does not break
the plan. An edge is blocked when any sample of the segment between its nodes (spaced half a
cell, endpoints included) falls in an obstacle cell (``OccupancyMap.obstacles()``: occupied and
explored >= 0.5) dilated by ``agent_radius``, or outside the map. Unknown cells are traversable
(optimistic, as AV-WaN). Default ``agent_radius`` 0: with 0.1 m cells a 0.1 m dilation grows
every obstacle by a whole cell, which walls off lattice nodes the simulator's navigation graph
keeps (its nodes need only 0.1 m clearance); the few edges the map shows free but the robot cannot
pass are learned by bumping (below).

Bumps. When a MOVE_FORWARD left the agent on the same node (a collision: the simulator keeps the
agent in place), the edge is remembered (its midpoint in odom) and blocked from then on, until
:meth:`WaypointPlanner.reset` (a new episode). Without it an edge the map cannot show blocked (a
table leg thinner than a cell, furniture closer than the robot's radius) would be retried until
the action budget runs out.

Paths. Unit-weight BFS from the goal gives hop distances; among the shortest paths the planner
takes one with the fewest turns (a backward pass over the BFS layers), so it spends the 10-action
budget on moves, as the simulator's oracle does. The plan is kept while it stays valid and
replanned when the map (or a bump) blocks one of its edges or the agent leaves it.

Cost (``time.perf_counter`` medians over 1000 calls on a shared 2-core development VM, default
config, a map of procedural home 12): a step that keeps its plan 0.1 ms (it checks only the
path's edges); a step that (re)plans 0.84 ms (lattice 0.47 ms + BFS and fewest-turn pass
0.5 ms); :func:`navigable_mask` 0.68 ms. Over closed-loop runs in the simulator a step averages
0.36 ms (p95 1.2 ms). Later, on a slower VM (CPU time, 500 calls, 21 x 21 lattice): building a
lattice 0.50 ms, its mask 0.05 ms since reachability is one labelling pass (0.40 ms as a BFS
wavefront).
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from avgen_perception.occupancy import OccupancyMap
from avgen_sim import kernels

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3  # as avgen_sim.navgraph
WAYPOINT_GRID = 9  # waypoints per side
NUM_WAYPOINTS = WAYPOINT_GRID * WAYPOINT_GRID
STOP_INDEX = NUM_WAYPOINTS // 2  # 40: the agent's own cell
_HALF = WAYPOINT_GRID // 2
DIRECTIONS = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.int64)  # (da, db) per lattice direction
# row d of x[_LEFT_OF] is row d + 1 of x (the heading a left turn from d gives), and so on
_LEFT_OF, _RIGHT_OF, _BEHIND = np.array([1, 2, 3, 0]), np.array([3, 0, 1, 2]), np.array([2, 3, 0, 1])


# -- waypoints ---------------------------------------------------------------------------------
def waypoint_offset(index: int) -> tuple[int, int]:
    """Waypoint index -> (forward, left) offset in grid steps: row = 4 - forward, col = 4 - left."""
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise ValueError(f"waypoint index must be an integer in 0..{NUM_WAYPOINTS - 1}, got {index!r}")
    if not 0 <= int(index) < NUM_WAYPOINTS:
        raise ValueError(f"waypoint index must be in 0..{NUM_WAYPOINTS - 1}, got {index}")
    row, col = divmod(int(index), WAYPOINT_GRID)
    return _HALF - row, _HALF - col


def waypoint_index(forward: int, left: int) -> int:
    """(forward, left) grid offset -> waypoint index (row 0 farthest ahead, col 0 farthest left)."""
    if not (-_HALF <= forward <= _HALF and -_HALF <= left <= _HALF) or int(forward) != forward or int(left) != left:
        raise ValueError(f"waypoint offsets must be integers in -{_HALF}..{_HALF}, got ({forward}, {left})")
    return int((_HALF - forward) * WAYPOINT_GRID + (_HALF - left))


def waypoint_position(index: int, pose: tuple[float, float, float], grid_size: float = 1.0) -> np.ndarray:
    """Odom (x, y) of a waypoint chosen at ``pose`` (x, y, yaw): the offset rotated by the yaw."""
    fwd, left = waypoint_offset(index)
    x, y, yaw = _pose(pose)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([x + grid_size * (c * fwd - s * left), y + grid_size * (s * fwd + c * left)])


_OFFSETS = np.array([waypoint_offset(i) for i in range(NUM_WAYPOINTS)], dtype=np.float64)  # (81, 2)


def waypoint_positions(indices: np.ndarray, pose: tuple[float, float, float], grid_size: float = 1.0) -> np.ndarray:
    """:func:`waypoint_position` of many waypoints chosen at one pose: (n, 2), the same values."""
    fwd, left = _OFFSETS[np.asarray(indices, dtype=np.int64)].T
    x, y, yaw = _pose(pose)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([x + grid_size * (c * fwd - s * left), y + grid_size * (s * fwd + c * left)])


# -- configuration and results -----------------------------------------------------------------
@dataclass(frozen=True)
class PlannerConfig:
    grid_size: float = 1.0  # lattice stride [m] = navigation grid (10 cells of 0.1 m)
    lattice_radius: int = 10  # lattice half-side in nodes around the decision pose
    max_actions: int = 10  # low-level actions per waypoint (AV-WaN)
    agent_radius: float = 0.0  # obstacle dilation [m] for edge checks (see the module docstring)
    bump_memory: bool = True  # block edges where MOVE_FORWARD did not move the agent
    seed: int = 0  # for the random action when no path exists

    def __post_init__(self) -> None:
        if not self.grid_size > 0:
            raise ValueError(f"grid_size must be positive, got {self.grid_size}")
        if self.lattice_radius < _HALF:
            raise ValueError(f"lattice_radius must cover the waypoint grid (>= {_HALF}), got {self.lattice_radius}")
        if self.max_actions < 1:
            raise ValueError(f"max_actions must be at least 1, got {self.max_actions}")
        if self.agent_radius < 0:
            raise ValueError(f"agent_radius must not be negative, got {self.agent_radius}")


class PlanStatus(enum.Enum):
    """Why :meth:`WaypointPlanner.step` returned what it returned."""

    ACTING = "acting"  # not done: execute ``action`` and call step again
    REACHED = "reached"  # done: the agent is at the waypoint (no action)
    MAX_ACTIONS = "max_actions"  # done: the action budget is spent (no action)
    UNREACHABLE = "unreachable"  # done: no path on the map; ``action`` is a random navigable action
    STOP = "stop"  # done: the centre waypoint; ``action`` is STOP


@dataclass(frozen=True)
class PlanStep:
    action: int | None  # the action to execute now, None when there is none
    status: PlanStatus
    actions_taken: int  # low-level actions executed for this waypoint before this step
    path: np.ndarray  # (P, 2) odom (x, y) of the planned nodes from the agent's node to the goal; empty if none

    @property
    def done(self) -> bool:
        """The policy must choose a new waypoint (after executing ``action`` if there is one)."""
        return self.status is not PlanStatus.ACTING


# -- the lattice -------------------------------------------------------------------------------
class Lattice:
    """The planning lattice anchored at a pose over an occupancy map (see the module docstring).

    ``open[d, i, j]``: the agent can move from node (i - R, j - R) in direction d. ``bumps``: (B, 2)
    odom points of edges found blocked by collisions; ``obstacles``: a bool grid of the map's shape
    to use instead of ``occupancy.obstacles()`` (ground truth, in tests and studies)."""

    def __init__(
        self,
        occupancy: OccupancyMap,
        anchor: tuple[float, float, float],
        config: PlannerConfig | None = None,
        bumps: np.ndarray | None = None,
        obstacles: np.ndarray | None = None,
    ) -> None:
        self.config = cfg = config or PlannerConfig()
        self.anchor = ax, ay, ayaw = _pose(anchor)
        self.radius = R = int(cfg.lattice_radius)
        self.size = n = 2 * R + 1
        g = cfg.grid_size
        c, s = np.cos(ayaw), np.sin(ayaw)
        self._axes = np.array([[c, s], [-s, c]]) * g  # rows: odom displacement of one step along a / b
        k = np.arange(-R, R + 1, dtype=np.float64)
        a, b = np.meshgrid(k, k, indexing="ij")
        self.xy = np.stack(
            [ax + a * self._axes[0, 0] + b * self._axes[1, 0], ay + a * self._axes[0, 1] + b * self._axes[1, 1]], -1
        )

        self.open = np.zeros((4, n, n), dtype=bool)
        if kernels.compiled() and obstacles is None:
            # every edge read from the map at its samples and their dilation disks (segments_free's
            # test, which answers as EdgeChecker's dilated block does), in one pass
            free0 = np.empty((n - 1, n), dtype=bool)
            free1 = np.empty((n, n - 1), dtype=bool)
            oc = occupancy.config
            di, dj = _disk(oc.cell_size, cfg.agent_radius)
            _edges_kernel(
                self.xy, _ramp(_samples(cfg, occupancy)), oc.origin[0], oc.origin[1], oc.cell_size,
                occupancy.occupied, occupancy.explored, np.float32(oc.obstacle_threshold), di, dj,
                _bump_points(bumps), 0.25 * cfg.grid_size, free0, free1,
            )  # fmt: skip
        else:
            edges = EdgeChecker(occupancy, self.xy, cfg, bumps, obstacles)
            free0 = edges.free(self.xy[:-1, :], self.xy[1:, :])  # edges (i, j) - (i + 1, j)
            free1 = edges.free(self.xy[:, :-1], self.xy[:, 1:])  # edges (i, j) - (i, j + 1)
        self.open[0, :-1, :] = free0  # forward from i
        self.open[2, 1:, :] = free0  # back from i + 1
        self.open[1, :, :-1] = free1  # left from j
        self.open[3, :, 1:] = free1  # right from j + 1

    # -- frames ------------------------------------------------------------------------------
    def position(self, node: tuple[int, int]) -> np.ndarray:
        """Odom (x, y) of node (a, b)."""
        a, b = node
        return self.xy[a + self.radius, b + self.radius].copy()

    def contains(self, node: tuple[int, int]) -> bool:
        return abs(node[0]) <= self.radius and abs(node[1]) <= self.radius

    def can_move(self, node: tuple[int, int], direction: int) -> bool:
        return self.contains(node) and bool(self.open[direction % 4, node[0] + self.radius, node[1] + self.radius])

    # -- search ------------------------------------------------------------------------------
    def distances_to(self, goal: tuple[int, int], until: tuple[int, int] | None = None) -> np.ndarray:
        """(n, n) int hop counts from every node to ``goal`` (-1: unreachable); BFS wavefront.

        With ``until``, the search stops after the layer that reaches that node (farther nodes
        stay -1): all a single plan needs."""
        n, R = self.size, self.radius
        dist = np.full((n, n), -1, dtype=np.int64)
        if not self.contains(goal):
            return dist
        if kernels.compiled():
            stop = until is not None and self.contains(until)
            _distances_kernel(self.open, goal[0] + R, goal[1] + R, stop, *(until if stop else (0, 0)), R, dist)
            return dist
        front = np.zeros((n, n), dtype=bool)
        front[goal[0] + R, goal[1] + R] = True
        dist[front] = 0
        o = self.open
        k = 0
        while front.any():
            k += 1
            new = np.zeros_like(front)
            # node p joins when it can move in direction d onto a frontier node p + delta_d
            new[:-1, :] |= o[0, :-1, :] & front[1:, :]
            new[1:, :] |= o[2, 1:, :] & front[:-1, :]
            new[:, :-1] |= o[1, :, :-1] & front[:, 1:]
            new[:, 1:] |= o[3, :, 1:] & front[:, :-1]
            new &= dist < 0
            dist[new] = k
            front = new
            if until is not None and self.contains(until) and new[until[0] + R, until[1] + R]:
                break
        return dist

    def reachable(self) -> np.ndarray:
        """(n, n) bool: the nodes with a path from the anchor (any length; edges are undirected).

        As the connected component of the anchor in an image at twice the lattice's resolution:
        nodes on even pixels, each open edge on the pixel between its nodes; one labelling pass
        instead of a wavefront loop of up to 2 * (n - 1) layers (0.4 ms at 21 x 21)."""
        n, R = self.size, self.radius
        if kernels.compiled():
            out = np.zeros((n, n), dtype=bool)
            _reachable_kernel(self.open, R, out)
            return out
        image = np.zeros((2 * n - 1, 2 * n - 1), dtype=bool)
        image[::2, ::2] = True
        image[1::2, ::2] = self.open[0, :-1, :]  # edge (i, j) - (i + 1, j)
        image[::2, 1::2] = self.open[1, :, :-1]  # edge (i, j) - (i, j + 1)
        labels, _ = ndimage.label(image)  # 4-connected: an edge pixel touches only its two nodes
        nodes = labels[::2, ::2]
        return nodes == nodes[R, R]

    def turns_to(self, dist: np.ndarray, up_to: int | None = None) -> np.ndarray:
        """(4, n, n) fewest turns along a shortest path to the goal from (heading, node); a large
        number where unreachable. Computed layer by layer from the goal (BFS order), for the
        layers up to ``up_to`` hops (all by default)."""
        n = self.size
        big = 1 << 20
        if kernels.compiled():
            last = int(dist.max()) if up_to is None else min(int(up_to), int(dist.max()))
            out = np.full((4, n, n), big, dtype=np.int64)
            _turns_kernel(self.open, dist, last, out)
            return out
        flat_dist = np.append(dist.ravel(), -2)  # index n * n: "no neighbour"
        turns = np.full((4, n * n + 1), big, dtype=np.int64)
        turns[:, :-1][:, flat_dist[:-1] == 0] = 0
        nb = self._neighbour_index()
        open_flat = self.open.reshape(4, -1)
        last = int(dist.max()) if up_to is None else min(int(up_to), int(dist.max()))
        for k in range(1, last + 1):
            layer = np.flatnonzero(flat_dist[:-1] == k)
            nbl = nb[:, layer]  # (4, L) neighbour of each layer node per direction
            # moving in direction d onto a node one hop closer keeps heading d
            ok = open_flat[:, layer] & (flat_dist[nbl] == k - 1)
            fwd = np.where(ok, np.take_along_axis(turns, nbl, axis=1), big)
            turns[:, layer] = np.minimum.reduce([fwd, fwd[_LEFT_OF] + 1, fwd[_RIGHT_OF] + 1, fwd[_BEHIND] + 2])
        return turns[:, :-1].reshape(4, n, n)

    def _neighbour_index(self) -> np.ndarray:
        """(4, n * n) flat index of each node's neighbour per direction (n * n where none)."""
        n = self.size
        i, j = np.divmod(np.arange(n * n), n)
        out = np.empty((4, n * n), dtype=np.int64)
        for d, (da, db) in enumerate(DIRECTIONS.tolist()):
            a, b = i + da, j + db
            out[d] = np.where((a >= 0) & (a < n) & (b >= 0) & (b < n), a * n + b, n * n)
        return out

    def plan(self, start: tuple[int, int], heading: int, goal: tuple[int, int]) -> list[tuple[int, int]] | None:
        """Nodes of a shortest path (fewest turns among them) from ``start`` to ``goal``, or None."""
        if not (self.contains(start) and self.contains(goal)):
            return None
        R = self.radius
        dist = self.distances_to(goal, until=start)
        hops = int(dist[start[0] + R, start[1] + R])
        if hops < 0:
            return None
        turns = self.turns_to(dist, up_to=hops)
        path = [start]
        node, h = start, heading % 4
        while node != goal:
            i, j = node[0] + R, node[1] + R
            here = dist[i, j]
            options = []  # (turn cost + turns left, preference, direction)
            for rel, cost in ((0, 0), (1, 1), (-1, 1), (2, 2)):
                d = (h + rel) % 4
                nb = (node[0] + DIRECTIONS[d][0], node[1] + DIRECTIONS[d][1])
                if self.open[d, i, j] and dist[nb[0] + R, nb[1] + R] == here - 1:
                    options.append((cost + turns[d, nb[0] + R, nb[1] + R], cost, d))
            _, _, h = min(options)
            node = (node[0] + int(DIRECTIONS[h][0]), node[1] + int(DIRECTIONS[h][1]))
            path.append(node)
        return path


class EdgeChecker:
    """Which straight segments the agent may follow on the map (the lattice's edge test).

    A segment is blocked when one of its samples (half a cell apart, endpoints included) lies in an
    obstacle cell dilated by ``agent_radius`` or outside the map, or when its midpoint is within a
    quarter grid step of a bump. Only the block of the map around ``extent_xy`` (odom points, any
    shape (..., 2)) is read, so the cost follows the lattice, not the map."""

    def __init__(
        self,
        occupancy: OccupancyMap,
        extent_xy: np.ndarray,
        config: PlannerConfig | None = None,
        bumps: np.ndarray | None = None,
        obstacles: np.ndarray | None = None,
    ) -> None:
        self.config = cfg = config or PlannerConfig()
        self.occupancy = occupancy
        res = occupancy.config.cell_size
        k = int(np.floor(cfg.agent_radius / res + 1e-9))  # dilation radius in cells
        rows, cols = occupancy.world_to_cell(extent_xy[..., 0], extent_xy[..., 1])
        r0, r1 = int(rows.min()) - k - 1, int(rows.max()) + k + 2
        c0, c1 = int(cols.min()) - k - 1, int(cols.max()) + k + 2
        window = np.ones((r1 - r0, c1 - c0), dtype=bool)  # outside the map is blocked
        n_rows, n_cols = occupancy.shape
        gr0, gr1, gc0, gc1 = max(r0, 0), min(r1, n_rows), max(c0, 0), min(c1, n_cols)
        if gr1 > gr0 and gc1 > gc0:
            block = occupancy.obstacles((gr0, gr1, gc0, gc1)) if obstacles is None else obstacles[gr0:gr1, gc0:gc1]
            window[gr0 - r0 : gr1 - r0, gc0 - c0 : gc1 - c0] = block
        if k > 0:
            h, w = window.shape
            grown = window.copy()
            for di in range(-k, k + 1):
                for dj in range(-k, k + 1):
                    if (di or dj) and np.hypot(di, dj) * res <= cfg.agent_radius + 1e-9:
                        grown[max(di, 0) : h + min(di, 0), max(dj, 0) : w + min(dj, 0)] |= window[
                            max(-di, 0) : h + min(-di, 0), max(-dj, 0) : w + min(-dj, 0)
                        ]
            window = grown
        self.blocked = window
        self.offset = (r0, c0)
        self.bumps = _bump_points(bumps)

    def free(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Bool (...) for segments p[...] -> q[...] (odom, shape (..., 2))."""
        p = np.asarray(p, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
        row, col = _sample_cells(self.occupancy, p, q, self.config)
        row = row - self.offset[0]
        col = col - self.offset[1]
        h, w = self.blocked.shape
        ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        if ok.all():  # always, for segments inside the extent the checker was built for
            hit = self.blocked[row, col]
        else:
            hit = ~ok
            hit[ok] = self.blocked[row[ok], col[ok]]
        return ~hit.any(axis=-1) & ~_near_bump(p, q, self.bumps, self.config)


def _bump_points(bumps: np.ndarray | None) -> np.ndarray:
    return np.zeros((0, 2)) if bumps is None else np.asarray(bumps, dtype=np.float64).reshape(-1, 2)


@functools.lru_cache(maxsize=8)
def _ramp(steps: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, steps)
    t.flags.writeable = False
    return t


def _samples(cfg: PlannerConfig, occupancy: OccupancyMap) -> int:
    return int(np.ceil(cfg.grid_size / (0.5 * occupancy.config.cell_size))) + 1


@functools.lru_cache(maxsize=8)
def _disk(res: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell offsets (di, dj) within ``radius`` of a cell (the dilation of the edge test)."""
    k = int(np.floor(radius / res + 1e-9))
    di, dj = np.mgrid[-k : k + 1, -k : k + 1]
    disk = np.hypot(di, dj) * res <= radius + 1e-9
    out = (di[disk].astype(np.int64), dj[disk].astype(np.int64))
    for a in out:
        a.flags.writeable = False
    return out


def _sample_cells(occupancy: OccupancyMap, p: np.ndarray, q: np.ndarray, cfg: PlannerConfig):
    """(row, col) cells (..., S) of the samples of segments p -> q, half a cell apart, ends included."""
    t = _ramp(_samples(cfg, occupancy))
    xs = p[..., 0, None] + (q[..., 0] - p[..., 0])[..., None] * t
    ys = p[..., 1, None] + (q[..., 1] - p[..., 1])[..., None] * t
    return occupancy.world_to_cell(xs, ys)


def _near_bump(p: np.ndarray, q: np.ndarray, bumps: np.ndarray, cfg: PlannerConfig) -> np.ndarray:
    """Bool (...): the segment's midpoint is within a quarter grid step of a bump."""
    if not len(bumps):
        return np.zeros(p.shape[:-1], dtype=bool)
    mid = 0.5 * (p + q)
    d = np.hypot(mid[..., None, 0] - bumps[:, 0], mid[..., None, 1] - bumps[:, 1])
    return (d < 0.25 * cfg.grid_size).any(axis=-1)


def segments_free(
    occupancy: OccupancyMap,
    p: np.ndarray,
    q: np.ndarray,
    config: PlannerConfig | None = None,
    bumps: np.ndarray | None = None,
) -> np.ndarray:
    """``EdgeChecker(occupancy, extent, config, bumps).free(p, q)`` for a few segments: the same
    answer, read from the map at the samples (and their dilation disks) instead of building the
    dilated block around them. A kept plan is checked this way at every step: its 1-10 edges
    need a few hundred cells, the block a few thousand."""
    cfg = config or PlannerConfig()
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if kernels.compiled() and p.ndim == 2:
        oc = occupancy.config
        out = np.empty(len(p), dtype=bool)
        di, dj = _disk(oc.cell_size, cfg.agent_radius)
        _segments_free_kernel(
            p, q, _ramp(_samples(cfg, occupancy)), oc.origin[0], oc.origin[1], oc.cell_size, occupancy.occupied,
            occupancy.explored, np.float32(oc.obstacle_threshold), di, dj, _bump_points(bumps),
            0.25 * cfg.grid_size, out,
        )  # fmt: skip
        return out
    row, col = _sample_cells(occupancy, p, q, cfg)
    res = occupancy.config.cell_size
    k = int(np.floor(cfg.agent_radius / res + 1e-9))
    if k > 0:
        di, dj = np.mgrid[-k : k + 1, -k : k + 1]
        disk = np.hypot(di, dj) * res <= cfg.agent_radius + 1e-9
        row = (row[..., None] + di[disk]).reshape(*row.shape[:-1], -1)
        col = (col[..., None] + dj[disk]).reshape(*col.shape[:-1], -1)
    n_rows, n_cols = occupancy.shape
    inside = (row >= 0) & (row < n_rows) & (col >= 0) & (col < n_cols)  # outside the map is blocked
    r, c = np.where(inside, row, 0), np.where(inside, col, 0)
    thr = occupancy.config.obstacle_threshold
    hit = ~inside | ((occupancy.occupied[r, c] >= thr) & (occupancy.explored[r, c] >= thr))
    return ~hit.any(axis=-1) & ~_near_bump(p, q, _bump_points(bumps), cfg)


def _direction(p: tuple[int, int], q: tuple[int, int]) -> int:
    delta = (q[0] - p[0], q[1] - p[1])
    for d, (da, db) in enumerate(DIRECTIONS.tolist()):
        if (da, db) == delta:
            return d
    raise ValueError(f"nodes {p} and {q} are not lattice neighbours")


def snap_pose(
    anchor: tuple[float, float, float], pose: tuple[float, float, float], grid_size: float = 1.0
) -> tuple[tuple[int, int], int]:
    """(node (a, b), heading 0..3) of the lattice anchored at ``anchor`` nearest to ``pose``."""
    x, y, yaw = _pose(pose)
    ax, ay, ayaw = _pose(anchor)
    c, s = np.cos(ayaw), np.sin(ayaw)
    dx, dy = x - ax, y - ay
    a = round((c * dx + s * dy) / grid_size)
    b = round((-s * dx + c * dy) / grid_size)
    heading = round((yaw - ayaw) / (0.5 * np.pi)) % 4
    return (int(a), int(b)), int(heading)


def _pose(pose) -> tuple[float, float, float]:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"pose must be three finite numbers (x, y, yaw), got {pose!r}")
    return float(p[0]), float(p[1]), float(p[2])


def navigable_mask(
    occupancy: OccupancyMap,
    pose: tuple[float, float, float],
    config: PlannerConfig | None = None,
    bumps: np.ndarray | None = None,
) -> np.ndarray:
    """(81,) bool: which waypoints have a path on the lattice anchored at ``pose`` (any length,
    within the lattice). The centre (STOP) is always True. This masks the policy's softmax."""
    return lattice_mask(Lattice(occupancy, pose, config, bumps))


def lattice_mask(lattice: Lattice) -> np.ndarray:
    """:func:`navigable_mask` of a lattice already built at the decision pose."""
    R = lattice.radius
    k = np.arange(_HALF, -_HALF - 1, -1)  # row r -> forward 4 - r, col c -> left 4 - c
    mask = lattice.reachable()[np.ix_(k + R, k + R)]
    out = mask.ravel()
    out[STOP_INDEX] = True
    return out


# -- the planner -------------------------------------------------------------------------------
class WaypointPlanner:
    """Turns waypoints into low-level actions, one :meth:`step` per simulator step.

    Usage: ``set_waypoint(index, pose)`` at a decision, then repeatedly ``s = step(map, pose)``
    with the *updated* map and the current pose; execute ``s.action`` when not None; once
    ``s.done``, ask the policy for the next waypoint."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self.rng = np.random.default_rng(self.config.seed)
        self._bumps: list[tuple[float, float]] = []
        self.replans = 0
        self._goal_xy: np.ndarray | None = None
        self._anchor: tuple[float, float, float] | None = None
        self._index: int | None = None
        self._goal_node: tuple[int, int] = (0, 0)
        self._path: list[tuple[int, int]] | None = None
        self._taken = 0
        self._last: tuple[tuple[float, float, float], int] | None = None  # (pose, action) of the last step
        self._handed: tuple[Lattice, int] | None = None  # (lattice, bumps then): set_waypoint's, for one step

    def reset(self, seed: int | None = None) -> None:
        """A new episode: forget bumps and the current waypoint; reseed the random actions."""
        self.rng = np.random.default_rng(self.config.seed if seed is None else seed)
        self._bumps.clear()
        self.replans = 0
        self._goal_xy = self._anchor = self._index = self._path = self._last = self._handed = None
        self._taken = 0

    def configure(self, config: PlannerConfig) -> None:
        """New settings (``ros2 param set``), used from the next step on: the path is planned
        again; with a new ``grid_size`` the current waypoint keeps its anchor and lattice offset
        (its goal moves onto the new lattice) and the actions already taken still count; a new
        ``seed`` reseeds the random actions at the next :meth:`reset`."""
        old, self.config = self.config, config
        self._path = self._handed = None
        if self._anchor is not None and config.grid_size != old.grid_size:
            taken = self._taken
            self._set(self._anchor, self._goal_node)
            self._taken = taken

    @property
    def bumps(self) -> np.ndarray:
        """(B, 2) odom midpoints of edges blocked by collisions."""
        return np.array(self._bumps, dtype=np.float64).reshape(-1, 2)

    @property
    def goal(self) -> np.ndarray | None:
        return None if self._goal_xy is None else self._goal_xy.copy()

    def _bump_array(self) -> np.ndarray | None:
        return self.bumps if self.config.bump_memory and self._bumps else None

    def set_waypoint(self, index: int, pose: tuple[float, float, float], lattice: Lattice | None = None) -> np.ndarray:
        """Start executing waypoint ``index`` chosen at ``pose``; returns its odom (x, y).

        ``lattice``: the one :meth:`navigable_lattice` built at ``pose`` for this decision, when
        the map has not changed since; the first :meth:`step` plans on it instead of building the
        same lattice again (in training scenes, 38 % fewer lattices over 320 random waypoints)."""
        offset = waypoint_offset(index)
        self._index = int(index)
        goal = self._set(pose, offset)
        if lattice is not None and lattice.anchor == self._anchor and lattice.config == self.config:
            self._handed = (lattice, len(self._bumps))
        return goal

    def set_goal(self, goal_xy: tuple[float, float], pose: tuple[float, float, float]) -> np.ndarray:
        """Start moving to an odom point (snapped to the lattice anchored at ``pose``)."""
        anchor = _pose(pose)
        c, s = np.cos(anchor[2]), np.sin(anchor[2])
        dx, dy = goal_xy[0] - anchor[0], goal_xy[1] - anchor[1]
        g = self.config.grid_size
        a, b = round((c * dx + s * dy) / g), round((-s * dx + c * dy) / g)
        R = self.config.lattice_radius
        if abs(a) > R or abs(b) > R:
            raise ValueError(f"goal {tuple(goal_xy)} is outside the planning lattice ({R} nodes) around {pose}")
        self._index = None
        return self._set(anchor, (int(a), int(b)))

    def _set(self, pose, offset: tuple[int, int]) -> np.ndarray:
        self._anchor = _pose(pose)
        self._goal_node = offset
        x, y, yaw = self._anchor
        c, s = np.cos(yaw), np.sin(yaw)
        g = self.config.grid_size
        self._goal_xy = np.array([x + g * (c * offset[0] - s * offset[1]), y + g * (s * offset[0] + c * offset[1])])
        self._path = None
        self._taken = 0
        return self._goal_xy.copy()

    def lattice(self, occupancy: OccupancyMap) -> Lattice:
        """The lattice of the current waypoint over ``occupancy`` (bumps included)."""
        if self._anchor is None:
            raise RuntimeError("no waypoint set: call set_waypoint first")
        return Lattice(occupancy, self._anchor, self.config, self._bump_array())

    def navigable_mask(self, occupancy: OccupancyMap, pose: tuple[float, float, float]) -> np.ndarray:
        """:func:`navigable_mask` with this planner's bumps."""
        return lattice_mask(self.navigable_lattice(occupancy, pose))

    def navigable_lattice(self, occupancy: OccupancyMap, pose: tuple[float, float, float]) -> Lattice:
        """The lattice :meth:`navigable_mask` reads (``lattice_mask`` of it is the mask), to hand
        to :meth:`set_waypoint` with the decision."""
        return Lattice(occupancy, pose, self.config, self._bump_array())

    def step(self, occupancy: OccupancyMap, pose: tuple[float, float, float]) -> PlanStep:
        """The next action towards the waypoint, given the map and the current odometry pose."""
        if self._anchor is None:
            raise RuntimeError("no waypoint set: call set_waypoint first")
        pose = _pose(pose)
        self._learn_bump(pose)
        handed, self._handed = self._handed, None
        taken = self._taken
        empty = np.zeros((0, 2))
        if self._index == STOP_INDEX:
            return self._act(STOP, PlanStatus.STOP, pose, empty)
        node, heading = snap_pose(self._anchor, pose, self.config.grid_size)
        goal = self._goal_node
        if node == goal:
            return PlanStep(None, PlanStatus.REACHED, taken, self._node_xy_list([goal]))
        if taken >= self.config.max_actions:
            return PlanStep(None, PlanStatus.MAX_ACTIONS, taken, empty)
        path = self._path
        path = path[path.index(node) :] if path is not None and node in path else None
        if path is not None:  # keep the plan while the map shows it open (checking only its edges)
            xy = self._node_xy_list(path)
            if not segments_free(occupancy, xy[:-1], xy[1:], self.config, self._bump_array()).all():
                path = None
        if path is None:
            # a lattice handed over with the waypoint holds as long as no bump was learned since
            fresh = handed is not None and handed[1] == len(self._bumps)
            lattice = handed[0] if fresh else self.lattice(occupancy)
            path = lattice.plan(node, heading, goal)
            self.replans += 1
            if path is None:
                self._path = None
                return self._act(self._random_action(lattice, node, heading), PlanStatus.UNREACHABLE, pose, empty)
        self._path = path
        rel = (_direction(path[0], path[1]) - heading) % 4
        action = MOVE_FORWARD if rel == 0 else TURN_RIGHT if rel == 3 else TURN_LEFT
        return self._act(action, PlanStatus.ACTING, pose, self._node_xy_list(path))

    def _act(self, action: int, status: PlanStatus, pose: tuple[float, float, float], path: np.ndarray) -> PlanStep:
        step = PlanStep(action, status, self._taken, path)
        self._taken += 1
        self._last = (pose, action)
        return step

    def _learn_bump(self, pose: tuple[float, float, float]) -> None:
        """A MOVE_FORWARD that left the agent where it was blocks the edge it tried (in odom)."""
        last, self._last = self._last, None
        if last is None or not self.config.bump_memory:
            return
        (x0, y0, yaw0), action = last
        g = self.config.grid_size
        if action == MOVE_FORWARD and np.hypot(pose[0] - x0, pose[1] - y0) < 0.5 * g:
            self._bumps.append((x0 + 0.5 * g * np.cos(yaw0), y0 + 0.5 * g * np.sin(yaw0)))
            self._path = None

    def _random_action(self, lattice: Lattice, node: tuple[int, int], heading: int) -> int:
        choices = [TURN_LEFT, TURN_RIGHT]
        if lattice.can_move(node, heading):
            choices.append(MOVE_FORWARD)
        return int(self.rng.choice(choices))

    def _node_xy_list(self, nodes: list[tuple[int, int]]) -> np.ndarray:
        """(P, 2) odom (x, y) of lattice nodes of the current waypoint."""
        x, y, yaw = self._anchor
        g = self.config.grid_size
        c, s = np.cos(yaw), np.sin(yaw)
        ab = np.asarray(nodes, dtype=np.float64).reshape(-1, 2)
        return np.column_stack([x + g * (c * ab[:, 0] - s * ab[:, 1]), y + g * (s * ab[:, 0] + c * ab[:, 1])])


# -- compiled kernels -------------------------------------------------------------------------------
@kernels.helper
def _segment_free(px, py, qx, qy, t, ox, oy, res, occ, exp, thr, di, dj, bumps, near) -> bool:
    """segments_free for one segment: no sample (nor its dilation disk) on an obstacle cell or
    off the map, and the midpoint not within ``near`` of a bump; the reference's arithmetic (the
    threshold comes as float32, as NumPy compares the float32 grids with a Python float)."""
    n_rows, n_cols = occ.shape
    for s in range(t.shape[0]):
        x = px + (qx - px) * t[s]
        y = py + (qy - py) * t[s]
        col = int(np.floor((x - ox) / res))
        row = int(np.floor((y - oy) / res))
        for k in range(di.shape[0]):
            r, c = row + di[k], col + dj[k]
            if r < 0 or r >= n_rows or c < 0 or c >= n_cols:
                return False
            if occ[r, c] >= thr and exp[r, c] >= thr:
                return False
    mx, my = 0.5 * (px + qx), 0.5 * (py + qy)
    for b in range(bumps.shape[0]):  # noqa: SIM110  (a loop: Numba compiles no generator in all())
        if np.hypot(mx - bumps[b, 0], my - bumps[b, 1]) < near:
            return False
    return True


@kernels.jit
def _segments_free_kernel(p, q, t, ox, oy, res, occ, exp, thr, di, dj, bumps, near, out):
    for i in range(p.shape[0]):
        out[i] = _segment_free(p[i, 0], p[i, 1], q[i, 0], q[i, 1], t, ox, oy, res, occ, exp, thr, di, dj, bumps, near)


@kernels.jit
def _edges_kernel(xy, t, ox, oy, res, occ, exp, thr, di, dj, bumps, near, free0, free1):
    """Lattice edges: free0[i, j] for (i, j) - (i + 1, j), free1[i, j] for (i, j) - (i, j + 1)."""
    n = xy.shape[0]
    for i in range(n):
        for j in range(n):
            if i + 1 < n:
                free0[i, j] = _segment_free(
                    xy[i, j, 0], xy[i, j, 1], xy[i + 1, j, 0], xy[i + 1, j, 1],
                    t, ox, oy, res, occ, exp, thr, di, dj, bumps, near,
                )  # fmt: skip
            if j + 1 < n:
                free1[i, j] = _segment_free(
                    xy[i, j, 0], xy[i, j, 1], xy[i, j + 1, 0], xy[i, j + 1, 1],
                    t, ox, oy, res, occ, exp, thr, di, dj, bumps, near,
                )  # fmt: skip


@kernels.jit
def _reachable_kernel(open_, R, out):
    """Lattice.reachable by a breadth-first search from the anchor over open edges."""
    n = out.shape[0]
    queue = np.empty(n * n, dtype=np.int64)
    out[R, R] = True
    queue[0] = R * n + R
    head, tail = 0, 1
    while head < tail:
        i, j = queue[head] // n, queue[head] % n
        head += 1
        for d in range(4):
            a = i + (1 if d == 0 else -1 if d == 2 else 0)
            b = j + (1 if d == 1 else -1 if d == 3 else 0)
            if 0 <= a < n and 0 <= b < n and open_[d, i, j] and not out[a, b]:
                out[a, b] = True
                queue[tail] = a * n + b
                tail += 1


@kernels.helper
def _neighbour(i: int, j: int, d: int) -> tuple[int, int]:
    """Node (i, j) moved one step in lattice direction d (DIRECTIONS)."""
    return i + (1 if d == 0 else -1 if d == 2 else 0), j + (1 if d == 1 else -1 if d == 3 else 0)


@kernels.jit
def _distances_kernel(open_, gi, gj, stop, ui, uj, R, dist):
    """Lattice.distances_to's wavefront, layer by layer: node p joins layer k when it can move onto
    a node of layer k - 1; with ``stop``, the search ends after the layer that reaches (ui, uj)."""
    n = dist.shape[0]
    front = np.empty(n * n, dtype=np.int64)
    new = np.empty(n * n, dtype=np.int64)
    dist[gi, gj] = 0
    front[0] = gi * n + gj
    size, k = 1, 0
    while size > 0:
        k += 1
        count = 0
        for f in range(size):
            fi, fj = front[f] // n, front[f] % n
            for d in range(4):  # p = front node moved back along d; p moves along d onto it
                pi, pj = _neighbour(fi, fj, (d + 2) % 4)
                if 0 <= pi < n and 0 <= pj < n and dist[pi, pj] < 0 and open_[d, pi, pj]:
                    dist[pi, pj] = k
                    new[count] = pi * n + pj
                    count += 1
        front, new = new, front
        size = count
        if stop and dist[ui + R, uj + R] == k:
            break


@kernels.jit
def _turns_kernel(open_, dist, last, turns):
    """Lattice.turns_to's layer-by-layer minimum: moving along d onto a node one hop closer keeps
    heading d; turning to d from the left or right costs 1, from behind 2."""
    n = dist.shape[0]
    big = 1 << 20
    fwd = np.empty(4, dtype=np.int64)
    for i in range(n):
        for j in range(n):
            if dist[i, j] == 0:
                for d in range(4):
                    turns[d, i, j] = 0
    for k in range(1, last + 1):
        for i in range(n):
            for j in range(n):
                if dist[i, j] != k:
                    continue
                for d in range(4):
                    a, b = _neighbour(i, j, d)
                    if 0 <= a < n and 0 <= b < n and open_[d, i, j] and dist[a, b] == k - 1:
                        fwd[d] = turns[d, a, b]
                    else:
                        fwd[d] = big
                for d in range(4):
                    turns[d, i, j] = min(
                        min(fwd[d], fwd[(d + 1) % 4] + 1), min(fwd[(d + 3) % 4] + 1, fwd[(d + 2) % 4] + 2)
                    )


def warm_up_kernels() -> None:
    from avgen_perception.occupancy import OccupancyConfig

    grid = OccupancyMap(OccupancyConfig(global_cells=64))
    lattice = Lattice(grid, (0.0, 0.0, 0.0), PlannerConfig(lattice_radius=4))
    lattice.reachable()
    lattice.plan((0, 0), 0, (2, 1))
    segments_free(grid, np.zeros((1, 2)), np.ones((1, 2)), PlannerConfig(), np.ones((1, 2)))


kernels.register_warm_up(__name__, warm_up_kernels)
