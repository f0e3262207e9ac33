"""The trajectory picture of an episode (topdown.draw_episode), shared by evaluate, show_scene and stack."""

from __future__ import annotations

import numpy as np

from avgen_sim.episodes import load_split, resolve
from avgen_sim.topdown import draw_episode, draw_scene
from avgen_sim.world import SceneLibrary


def test_draw_episode_is_the_scene_with_start_goal_and_paths(tmp_path):
    library = SceneLibrary()
    ep = load_split("test_unheard")[3]
    res = resolve(ep, library)
    g = res.entry.graph
    route = g.shortest_path(res.start_node, res.goal_node)
    nodes = [int(n) for n in route[:4]]
    draw_scene(
        res.entry.scene,
        g,
        tmp_path / "by_hand.png",
        start=(res.start_node, ep.start_heading),
        goal=res.goal_node,
        trajectory=nodes,
        shortest_path=route,
        title="t",
    )
    draw_episode(ep, library, tmp_path / "nodes.png", "t", trajectory=nodes)
    # Map points near the nodes snap to them; a point off the graph is left out.
    noisy = g.positions[nodes] + np.random.default_rng(0).uniform(-0.2, 0.2, (len(nodes), 2))
    draw_episode(ep, library, tmp_path / "xy.png", "t", trajectory_xy=np.vstack([noisy, [[1e3, 1e3]]]))
    expected = (tmp_path / "by_hand.png").read_bytes()
    assert expected[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "nodes.png").read_bytes() == expected
    assert (tmp_path / "xy.png").read_bytes() == expected
