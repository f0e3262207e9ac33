"""Top-down pictures of scenes: walls, furniture by height, the navigation graph, and optionally
an episode's start, goal, shortest path and the agent's trajectory (thesis figures 4.2-4.4)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from avgen_sim.episodes import Episode, resolve
from avgen_sim.navgraph import HEADING_VECTORS, NavGraph
from avgen_sim.scene import CLUTTER, FIXTURE, FURNITURE, WALL, Scene
from avgen_sim.world import SceneLibrary

COLOURS = {WALL: "#2b2b2b", FURNITURE: "#b08d57", CLUTTER: "#d9cfa8", FIXTURE: "#9bb7d4"}


def draw_scene(
    scene: Scene,
    graph: NavGraph | None = None,
    out: str | Path | None = None,
    start: tuple[int, int] | None = None,
    goal: int | None = None,
    trajectory: Sequence[int] | None = None,
    shortest_path: Sequence[int] | None = None,
    title: str | None = None,
    show_labels: bool = False,
    ax=None,
):
    """Draw the scene; save to ``out`` (PNG) when given. ``start`` is (node, heading)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    own = ax is None
    if own:
        w, h = scene.size
        fig, ax = plt.subplots(figsize=(max(4.0, w * 0.55), max(4.0, h * 0.55)), dpi=110)
    else:
        fig = ax.figure
    order = np.argsort([{CLUTTER: 0, FURNITURE: 1, FIXTURE: 2, WALL: 3}[int(k)] for k in scene.kinds], kind="stable")
    for i in order:
        x0, y0, x1, y1, _, z1 = scene.boxes[i]
        kind = int(scene.kinds[i])
        alpha = 1.0 if kind == WALL else (0.45 if kind == FIXTURE else 0.55 + 0.4 * min(z1, 2.0) / 2.0)
        ax.add_patch(
            Rectangle(
                (x0, y0),
                x1 - x0,
                y1 - y0,
                facecolor=COLOURS[kind],
                edgecolor="none",
                alpha=alpha,
                linestyle="--" if kind == FIXTURE else "-",
            )
        )
        if show_labels and kind == FURNITURE:
            ax.text((x0 + x1) / 2, (y0 + y1) / 2, scene.labels[i], fontsize=4, ha="center", va="center")
    for room in scene.rooms:
        ax.text(room.x0 + 0.1, room.y1 - 0.1, room.name.replace("_", " "), fontsize=5, va="top", color="#555")
    if graph is not None:
        p = graph.positions
        segs = [(p[a], p[b]) for a in range(graph.num_nodes) for b in graph.neighbors[a, :2] if b >= 0]
        ax.add_collection(LineCollection(segs, colors="#7fa7c9", linewidths=0.5, alpha=0.7))
        ax.scatter(p[:, 0], p[:, 1], s=4, c="#4a78a3", zorder=3)
        if shortest_path is not None and len(shortest_path) > 1:
            sp = p[np.asarray(shortest_path)]
            ax.plot(sp[:, 0], sp[:, 1], color="#2ca02c", lw=2.2, alpha=0.8, zorder=4, label="shortest path")
        if trajectory is not None and len(trajectory) > 1:
            tp = p[np.asarray(trajectory)]
            colours = plt.cm.Blues(np.linspace(0.95, 0.35, len(tp) - 1))
            ax.add_collection(LineCollection(list(itertools.pairwise(tp)), colors=colours, linewidths=2.0, zorder=5))
        if start is not None:
            node, heading = start
            sx, sy = p[node]
            dx, dy = HEADING_VECTORS[heading] * 0.35
            ax.scatter([sx], [sy], s=60, c="#1f77b4", marker="o", zorder=6, label="start")
            ax.arrow(sx, sy, dx, dy, width=0.04, color="#1f77b4", zorder=6)
        if goal is not None:
            gx, gy = p[goal]
            ax.scatter([gx], [gy], s=140, c="#d62728", marker="*", zorder=7, label="goal (sound)")
    xmin, ymin, xmax, ymax = scene.bounds
    ax.set_xlim(xmin - 0.3, xmax + 0.3)
    ax.set_ylim(ymin - 0.3, ymax + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or scene.scene_id, fontsize=8)
    if graph is not None and (start is not None or goal is not None):
        ax.legend(loc="upper right", fontsize=5, framealpha=0.8)
    if out is not None:
        fig.tight_layout()
        fig.savefig(out)
        if own:
            plt.close(fig)
    return ax


def draw_episode(
    episode: Episode,
    library: SceneLibrary,
    out: str | Path,
    title: str,
    trajectory: Sequence[int] | None = None,
    trajectory_xy: np.ndarray | None = None,
    show_labels: bool = False,
):
    """The picture of one benchmark episode (thesis figures 4.2-4.4): its scene and graph, the start
    with its heading, the goal, the shortest path in green and the agent's trajectory in blue.

    The trajectory is given as graph nodes (``trajectory``, as the evaluation records it) or as
    map-frame (x, y) points (``trajectory_xy``, e.g. odometry through ROS), which are snapped to the
    graph's nodes; points off the graph are left out. Saved to ``out`` (PNG)."""
    res = resolve(episode, library)
    g = res.entry.graph
    if trajectory is None and trajectory_xy is not None:
        trajectory = [n for n in (g.node_at(float(x), float(y)) for x, y in trajectory_xy) if n >= 0]
    return draw_scene(
        res.entry.scene,
        g,
        out,
        start=(res.start_node, episode.start_heading),
        goal=res.goal_node,
        trajectory=trajectory,
        shortest_path=g.shortest_path(res.start_node, res.goal_node),
        title=title,
        show_labels=show_labels,
    )
