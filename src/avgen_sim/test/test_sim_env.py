"""Environment API: gymnasium check_env, batched == single, rewards, odometry, depth obs."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from avgen_sim import sounds
from avgen_sim.env import AudioNavEnv, BatchedNavEnv, EnvConfig, RewardConfig
from avgen_sim.episodes import EpisodeSampler, load_split, scene_ids
from avgen_sim.navgraph import HEADING_YAW, MOVE_FORWARD, STOP, TURN_LEFT
from avgen_sim.world import SceneLibrary


@pytest.fixture(scope="module")
def library():
    return SceneLibrary()


def test_single_env_passes_gymnasium_check_env(library):
    env = AudioNavEnv(library, EpisodeSampler(library, scene_ids("train")[:2], sounds.split_ids("train"), seed=0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # infinite Box bounds are REP-118 depth, on purpose
        check_env(env, skip_render_check=True)


def test_reset_with_seed_is_reproducible(library):
    env = AudioNavEnv(library, EpisodeSampler(library, scene_ids("train")[:4], sounds.split_ids("train"), seed=0))
    _, a = env.reset(seed=3)
    _, b = env.reset(seed=3)
    assert a["episode"] == b["episode"]


def test_batched_equals_independent_single_envs(library):
    eps = load_split("val_unheard")[:6]
    rng = np.random.default_rng(0)
    actions = rng.choice(4, size=(60, 6), p=[0.02, 0.6, 0.19, 0.19])
    batch = BatchedNavEnv(library, eps, 6, autoreset=False)
    batch.reset(eps)
    singles = [BatchedNavEnv(library, [e], 1, autoreset=False) for e in eps]
    for s in singles:
        s.reset()
    done = np.zeros(6, dtype=bool)
    for a in actions:
        ob, rb, _tb, _trb, _ = batch.step(np.where(done, TURN_LEFT, a))
        for i, s in enumerate(singles):
            if done[i]:
                continue
            os_, rs, ts, _, _ = s.step(a[i : i + 1])
            assert rb[i] == pytest.approx(rs[0])
            assert np.array_equal(ob["depth"][i], os_["depth"][0])
            assert np.allclose(ob["pose"][i], os_["pose"][0])
            done[i] |= bool(ts[0])


def test_rewards_follow_geodesic_progress(library):
    ep = load_split("val_unheard")[3]
    cfg = EnvConfig(reward=RewardConfig(success_reward=10.0, distance_reward_scale=0.25, slack_reward=-0.01))
    env = BatchedNavEnv(library, [ep], 1, cfg, autoreset=False)
    env.reset()
    total = 0.0
    while True:
        before = env.distance[0]
        _, r, term, trunc, info = env.step(env.oracle_actions_now())
        expected = -0.01 + 0.25 * (before - env.distance[0]) + (10.0 if info["success"][0] else 0.0)
        assert r[0] == pytest.approx(expected, abs=1e-6)
        total += r[0]
        if term[0] or trunc[0]:
            break
    assert info["success"][0]
    assert total == pytest.approx(10.0 + 0.25 * ep.geodesic - 0.01 * ep.oracle_actions, abs=1e-4)


def test_odometry_starts_at_origin_and_follows_moves(library):
    ep = load_split("val_unheard")[4]
    env = BatchedNavEnv(library, [ep], 1, autoreset=False)
    obs = env.reset()
    assert np.allclose(obs["pose"][0], 0.0)
    g = env.resolved[0].entry.graph
    for _ in range(4):  # face a free direction
        if g.neighbors[env.local_node(0), env.heading[0]] >= 0:
            break
        obs, *_ = env.step(np.array([TURN_LEFT]))
    turned = obs["pose"][0][2]
    obs, *_ = env.step(np.array([MOVE_FORWARD]))
    x, y, yaw = obs["pose"][0]
    assert yaw == pytest.approx(turned)
    assert (x, y) == pytest.approx((np.cos(turned) * g.grid_size, np.sin(turned) * g.grid_size), abs=1e-6)


def test_depth_observation_is_the_render_at_the_pose(library):
    ep = load_split("val_unheard")[5]
    env = BatchedNavEnv(library, [ep], 1, autoreset=False)
    obs = env.reset()
    res = env.resolved[0]
    x, y = res.entry.graph.positions[res.start_node]
    direct = res.entry.depth.render(x, y, HEADING_YAW[ep.start_heading])
    assert np.array_equal(obs["depth"][0, ..., 0], direct)


def test_autoreset_reports_metrics_and_starts_the_next_episode(library):
    eps = load_split("val_unheard")[:3]
    env = BatchedNavEnv(library, eps, 1, autoreset=True)
    env.reset()
    _, _, term, _, info = env.step(np.array([STOP]))
    assert term[0] and 0 in info["metrics"]
    assert env.episodes[0] == eps[1] and env.steps[0] == 0


def test_bad_actions_are_rejected(library):
    env = BatchedNavEnv(library, load_split("val_unheard")[:1], 1)
    env.reset()
    with pytest.raises(ValueError, match=r"actions must be in 0\.\.3"):
        env.step(np.array([7]))
