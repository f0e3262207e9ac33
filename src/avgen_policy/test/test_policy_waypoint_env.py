"""The waypoint environment's helpers against direct definitions."""

from __future__ import annotations

import numpy as np
import pytest

from avgen_policy.waypoint_env import pool_max


def test_pool_max_is_the_maximum_of_each_block():
    rng = np.random.default_rng(3)
    x = rng.random((2, 12, 9)).astype(np.float32)
    out = pool_max(x, 3)
    assert out.shape == (2, 4, 3) and out.dtype == np.float32
    for c in range(2):
        for i in range(4):
            for j in range(3):
                assert out[c, i, j] == x[c, 3 * i : 3 * i + 3, 3 * j : 3 * j + 3].max()
    assert pool_max(x, 1) is x


def test_pool_max_rejects_sides_that_are_not_multiples():
    with pytest.raises(ValueError, match="multiples of 3"):
        pool_max(np.zeros((2, 10, 9)), 3)


def rollout(handover: bool, monkeypatch, decisions: int = 12) -> tuple[list, int]:
    """Seeded random waypoints in 3 envs of val_unheard; everything the env returns, and how
    many lattices the planners built."""
    from avgen_planner import planner as planner_module
    from avgen_policy.waypoint_env import WaypointEnv, WaypointEnvConfig
    from avgen_sim.episodes import load_split
    from avgen_sim.world import SceneLibrary

    built = 0
    lattice_init = planner_module.Lattice.__init__
    set_waypoint = planner_module.WaypointPlanner.set_waypoint

    def counting(self, *args, **kwargs):
        nonlocal built
        built += 1
        lattice_init(self, *args, **kwargs)

    def refusing(self, index, pose, lattice=None):  # the planner builds every lattice itself
        return set_waypoint(self, index, pose)

    eps = load_split("val_unheard")[:3]
    env = WaypointEnv(SceneLibrary(), eps, 3, WaypointEnvConfig(map_crop=48, map_pool=2))
    obs = env.reset(eps)
    rng = np.random.default_rng(5)
    out = []
    with monkeypatch.context() as m:
        m.setattr(planner_module.Lattice, "__init__", counting)
        if not handover:
            m.setattr(planner_module.WaypointPlanner, "set_waypoint", refusing)
        for _ in range(decisions):
            choice = np.array([rng.choice(np.flatnonzero(row)) for row in obs["navigable"]])
            obs, reward, done, info = env.step(choice)
            out.append((choice, obs, reward, done, info["low_steps"], sorted(info["metrics"].items())))
    return out, built


def test_handing_the_mask_lattice_to_the_planner_changes_nothing_but_the_work(monkeypatch):
    with_handover, built_with = rollout(True, monkeypatch)
    without, built_without = rollout(False, monkeypatch)
    for a, b in zip(with_handover, without, strict=True):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3])
        assert np.array_equal(a[4], b[4]) and a[5] == b[5]
        for key in a[1]:
            assert np.array_equal(a[1][key], b[1][key]), key
    assert sum(int(x[4].sum()) for x in without) > 12  # the planners did execute the waypoints
    assert built_with < built_without
