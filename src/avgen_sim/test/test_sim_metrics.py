"""Metrics equal hand computations on scripted trajectories; the oracle scores 1."""

from __future__ import annotations

import numpy as np
import pytest

from avgen_sim import sounds
from avgen_sim.env import BatchedNavEnv
from avgen_sim.episodes import load_split
from avgen_sim.metrics import episode_metrics, sna, soft_spl, spl
from avgen_sim.navgraph import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from avgen_sim.world import SceneLibrary


def test_formulas_by_hand():
    assert spl(1, 5.0, 7.0) == pytest.approx(5 / 7)
    assert spl(1, 5.0, 3.0) == pytest.approx(1.0)  # never above 1
    assert spl(0, 5.0, 5.0) == 0.0
    assert sna(1, 8, 10) == pytest.approx(0.8)
    assert sna(0, 8, 8) == 0.0
    assert soft_spl(2.0, 8.0, 10.0) == pytest.approx((1 - 2 / 8) * 8 / 10)
    assert soft_spl(12.0, 8.0, 10.0) == 0.0
    m = episode_metrics(True, 6.0, 8.0, 0.0, 20, 10, collisions=2)
    assert (m.spl, m.sna, m.soft_spl, m.success) == (pytest.approx(0.75), pytest.approx(0.5), pytest.approx(0.75), 1.0)
    assert np.allclose(spl([1, 0, 1], [4, 4, 4], [4, 4, 8]), [1, 0, 0.5])


@pytest.fixture(scope="module")
def library():
    return SceneLibrary()


@pytest.fixture(scope="module")
def episodes():
    return load_split("val_unheard")[:12]


def run(env: BatchedNavEnv, policy) -> dict:
    while True:
        _, _, _term, _trunc, info = env.step(policy(env))
        if "metrics" in info:
            return info["metrics"][0]


def test_oracle_follower_scores_one(library, episodes):
    for ep in episodes:
        env = BatchedNavEnv(library, [ep], 1, autoreset=False)
        env.reset()
        m = run(env, lambda e: e.oracle_actions_now())
        assert m["success"] == 1.0 and m["spl"] == pytest.approx(1.0) and m["sna"] == pytest.approx(1.0)
        assert m["num_actions"] == ep.oracle_actions
        assert m["path_length"] == pytest.approx(ep.geodesic)
        assert m["distance_to_goal"] == 0.0 and m["soft_spl"] == pytest.approx(1.0)


def test_wrong_stop_scores_zero(library, episodes):
    env = BatchedNavEnv(library, [episodes[0]], 1, autoreset=False)
    env.reset()
    _, _, term, _, info = env.step(np.array([STOP]))  # stop at the start: > 4 m from the goal
    m = info["metrics"][0]
    assert term[0] and m["success"] == 0 and m["spl"] == 0 and m["sna"] == 0
    assert m["distance_to_goal"] == pytest.approx(episodes[0].geodesic)
    assert m["soft_spl"] == 0.0 and m["num_actions"] == 1


def test_detour_spl_is_geodesic_over_path(library, episodes):
    """Oracle, but first walk away two nodes and back (if possible): p = l + 4 hops' worth."""
    for ep in episodes:  # an episode whose start has two free nodes in a row in some direction
        env = BatchedNavEnv(library, [ep], 1, autoreset=False)
        env.reset()
        g = env.resolved[0].entry.graph
        n0 = env.local_node(0)
        ok = [h for h in range(4) if g.neighbors[n0, h] >= 0 and g.neighbors[g.neighbors[n0, h], h] >= 0]
        if ok:
            h = ok[0]
            break
    else:
        pytest.fail("no episode start with room for a detour")
    script = []
    turns = (h - int(env.heading[0])) % 4
    script += [TURN_LEFT] * turns + [MOVE_FORWARD, MOVE_FORWARD, TURN_LEFT, TURN_LEFT, MOVE_FORWARD, MOVE_FORWARD]
    for a in script:
        env.step(np.array([a]))
    assert env.local_node(0) == n0
    m = run(env, lambda e: e.oracle_actions_now())
    assert m["success"] == 1.0
    assert m["path_length"] == pytest.approx(ep.geodesic + 4 * g.grid_size)
    assert m["spl"] == pytest.approx(ep.geodesic / (ep.geodesic + 4 * g.grid_size))
    assert m["sna"] == pytest.approx(ep.oracle_actions / m["num_actions"])


def test_step_limit_fails_the_episode(library, episodes):
    env = BatchedNavEnv(library, [episodes[2]], 1, autoreset=False)
    env.reset()
    env.max_steps[0] = 7
    for _i in range(7):
        _, _, term, trunc, info = env.step(np.array([TURN_RIGHT]))
    assert not term[0] and trunc[0] and info["metrics"][0]["success"] == 0.0
    assert info["metrics"][0]["num_actions"] == 7


def test_sound_ids_of_episodes_exist():
    for ep in load_split("test_unheard")[:50]:
        assert sounds.spec_of(ep.sound_id).split == "test"
