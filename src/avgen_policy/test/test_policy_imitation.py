"""Imitation of the waypoint oracle: the oracle itself, the set-likelihood loss, DAgger's
mixture and schedule, and a trainer whose first updates imitate and whose later ones are PPO."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import torch

from avgen_planner.planner import STOP_INDEX, waypoint_positions
from avgen_policy.config import ImitationConfig, load_config
from avgen_policy.evaluation import evaluate
from avgen_policy.imitation import imitation_loss, mix_actions
from avgen_policy.trainer import Trainer
from avgen_policy.waypoint_env import WaypointEnv, WaypointEnvConfig
from avgen_sim.episodes import load_split
from avgen_sim.world import SceneLibrary


def test_set_loss_is_minus_the_log_of_the_sets_probability():
    logits = torch.tensor([[0.0, 1.0, 2.0, -1.0]])
    targets = torch.tensor([[False, True, True, False]])
    loss, acc = imitation_loss(logits, targets)
    p = torch.softmax(logits, -1)[0]
    assert loss.item() == pytest.approx(-float(torch.log(p[1] + p[2])), rel=1e-6)
    assert acc.item() == 1.0  # the argmax (index 2) is one of the choices
    _, wrong = imitation_loss(logits, torch.tensor([[True, False, False, False]]))
    assert wrong.item() == 0.0


def test_any_split_among_tied_choices_is_optimal():
    """A hard label among ties would pull towards one of them; the set loss does not care."""
    targets = torch.tensor([[True, True, False]])
    a, _ = imitation_loss(torch.tensor([[10.0, -10.0, -10.0]]), targets)
    b, _ = imitation_loss(torch.tensor([[10.0, 10.0, -10.0]]), targets)
    assert a.item() < 1e-6 and b.item() < 1e-6
    logits = torch.zeros(1, 3, requires_grad=True)
    imitation_loss(logits, targets)[0].backward()
    g = logits.grad[0]
    assert g[0] < 0 and g[1] < 0 and g[2] > 0 and g[0] == g[1]  # descent raises both choices equally


def test_arrival_weight_makes_the_loss_a_weighted_mean_over_decisions():
    """A weight of 3 on one of two samples is the same loss as that sample seen three times."""
    logits = torch.tensor([[0.0, 2.0, -1.0], [1.0, 0.0, 0.5]])
    targets = torch.tensor([[True, False, False], [False, True, False]])
    weighted, _ = imitation_loss(logits, targets, torch.tensor([3.0, 1.0]))
    repeated, _ = imitation_loss(logits[[0, 0, 0, 1]], targets[[0, 0, 0, 1]])
    assert weighted.item() == pytest.approx(repeated.item(), rel=1e-6)
    assert imitation_loss(logits, targets, torch.ones(2))[0].item() == pytest.approx(
        imitation_loss(logits, targets)[0].item(), rel=1e-6
    )
    with pytest.raises(ValueError, match="arrival_weight must be a finite number above 0"):
        ImitationConfig(updates=1, arrival_weight=0.0)
    with pytest.raises(ValueError, match="finite"):
        ImitationConfig(updates=1, arrival_weight=float("inf"))


def test_beta_falls_linearly_and_the_phase_ends():
    cfg = ImitationConfig(updates=10, beta_start=1.0, beta_end=0.2, beta_updates=4)
    assert [cfg.beta(u) for u in (0, 2, 4, 9)] == pytest.approx([1.0, 0.6, 0.2, 0.2])
    assert cfg.active(9) and not cfg.active(10)
    assert ImitationConfig(updates=4).beta(2) == pytest.approx(0.5)  # beta_updates 0: over all updates
    with pytest.raises(ValueError, match=r"beta_end must be in 0..1"):
        ImitationConfig(updates=1, beta_end=1.5)


def test_mixture_takes_the_oracles_choices_with_probability_beta():
    rng = np.random.default_rng(0)
    targets = np.zeros((4000, 81), dtype=bool)
    targets[:, [3, 7]] = True
    policy = np.full(4000, 50)
    actions, oracle = mix_actions(policy, targets, 0.3, rng)
    assert abs(oracle.mean() - 0.3) < 0.03
    assert set(actions[oracle].tolist()) == {3, 7} and (actions[~oracle] == 50).all()
    assert (policy == 50).all()  # the input is not changed
    assert (mix_actions(policy, targets, 0.0, rng)[0] == 50).all()


@pytest.fixture(scope="module")
def oracle_rollout():
    """The waypoint oracle driving 6 val_unheard episodes; its labels at every decision."""
    library = SceneLibrary()
    eps = load_split("val_unheard")[:6]
    env = WaypointEnv(library, eps, 6, WaypointEnvConfig(map_crop=48, map_pool=2), autoreset=False, oracle_labels=True)
    obs = env.reset(eps)
    active = np.ones(6, dtype=bool)
    labels, metrics = [], {}
    for _ in range(40):
        if not active.any():
            break
        labels.append(
            (
                obs["oracle"].copy(),
                obs["navigable"].copy(),
                env.core.node - env.core.goal,
                active.copy(),
                obs["arrival"].copy(),
                env.core.distance.copy(),
            )
        )
        obs, _, done, info = env.step(env.oracle_waypoints(), active)
        metrics.update(info["metrics"])
        active &= ~done
    return labels, metrics


def test_oracle_finds_the_goal_through_the_agents_own_pipeline(oracle_rollout):
    _, metrics = oracle_rollout
    assert len(metrics) == 6
    assert sum(m["success"] for m in metrics.values()) >= 5, metrics  # 20 of 20 val_unheard measured
    assert np.mean([m["spl"] for m in metrics.values()]) > 0.7  # 0.94 measured


def test_oracle_labels_are_allowed_waypoints_and_stop_only_at_the_goal(oracle_rollout):
    labels, _ = oracle_rollout
    arrivals = 0
    for targets, navigable, offset_to_goal, active, arrival, distance in labels:
        # arrival: on the goal node or one 1 m hop from it (the val homes' grid is 1 m)
        assert (arrival[active] == (distance[active] <= 1.0 + 1e-9)).all()
        arrivals += int((arrival & active).sum())
        for e in np.flatnonzero(active):
            assert targets[e].any()
            assert not (targets[e] & ~navigable[e]).any()  # never a waypoint the mask forbids
            assert targets[e, STOP_INDEX] == (offset_to_goal[e] == 0)
            if targets[e, STOP_INDEX]:
                assert targets[e].sum() == 1 and arrival[e]
    assert arrivals >= 5  # at least the STOP decision of every successful episode


def test_probing_oracle_steps_off_the_goal_and_stops_on_its_second_arrival():
    """imitation.probe_goal: on its first arrival the oracle names a neighbour of the goal (the
    node straight ahead where it may go there), and STOPs only once it is back; it still finds
    every goal, in about two decisions more (6.4 against 4.4 on 40 val_unheard episodes)."""
    from avgen_policy.waypoint_env import AHEAD_INDEX

    library = SceneLibrary()
    eps = load_split("val_unheard")[:6]
    env = WaypointEnv(
        library,
        eps,
        6,
        WaypointEnvConfig(map_crop=48, map_pool=2, probe_goal=True),
        autoreset=False,
        oracle_labels=True,
    )
    obs = env.reset(eps)
    active = np.ones(6, dtype=bool)
    metrics, probes, stops = {}, 0, 0
    for _ in range(60):
        if not active.any():
            break
        hops = env.core.goal_hops()
        for e in np.flatnonzero(active):
            targets = obs["oracle"][e]
            assert targets.any() and not (targets & ~obs["navigable"][e]).any()
            if hops[e] == 0 and env.goal_arrivals[e] == 1:  # the probe: neighbours of the goal only
                probes += 1
                assert not targets[STOP_INDEX]
                pose, g = tuple(env.core.map_pose()[e]), env.core.entry(e).graph
                nodes = g.nodes_at(waypoint_positions(np.flatnonzero(targets), pose, g.grid_size))
                assert (nodes >= 0).all() and (env.core._hops[e][nodes] == 1).all()
                ahead = g.nodes_at(waypoint_positions(np.array([AHEAD_INDEX]), pose, g.grid_size))[0]
                if obs["navigable"][e, AHEAD_INDEX] and ahead >= 0 and env.core._hops[e][ahead] == 1:
                    assert np.flatnonzero(targets).tolist() == [AHEAD_INDEX]  # straight ahead where it may
            if targets[STOP_INDEX]:
                stops += 1
                assert hops[e] == 0 and env.goal_arrivals[e] >= 2
        obs, _, done, info = env.step(env.oracle_waypoints(), active)
        counted = env.goal_arrivals.copy()
        env.observe()  # observing again at the same decision counts no new arrival
        assert (env.goal_arrivals == counted).all()
        metrics.update(info["metrics"])
        active &= ~done
    assert len(metrics) == 6 and all(m["success"] for m in metrics.values()), metrics
    assert probes >= 6 and stops == 6
    # a new episode begins with no arrivals
    env.reset(eps)
    assert (env.goal_arrivals == 0).all()


def test_waypoint_oracle_is_an_evaluate_reference_agent():
    rows, _, kind = evaluate("waypoint_oracle", load_split("val_unheard")[:2], num_envs=2, progress=False)
    assert kind == "waypoint_oracle" and len(rows) == 2 and all(r["success"] for r in rows)


def test_imitation_updates_learn_the_oracle_then_ppo_takes_over(tmp_path: Path):
    """A supervised problem every run solves: the label loss on two fixed episodes falls. The
    replayed rollouts leave the update count and the schedule alone (14 rows, beta as planned)."""
    eps = load_split("val_unheard")[:2]  # a study, not model selection: any fixed episodes do
    cfg = load_config(
        "av_wan",
        "cpu",
        {
            "ppo": {"num_envs": 2, "num_steps": 8, "updates": 14, "lr": 1e-3, "minibatches": 1},
            "imitation": {"updates": 12, "beta_start": 1.0, "beta_end": 0.5, "beta_updates": 6, "replay": 3},
            "model": {"hidden": 32},
            "train": {"val_every": 10**6, "val_episodes": 2, "checkpoint_every": 50, "nproc": 1},
        },
    )
    Trainer(cfg, tmp_path, progress=False, episodes=eps).run()
    rows = list(csv.DictReader((tmp_path / "train.csv").read_text().splitlines()))
    beta = [float(r["beta"]) for r in rows]
    assert beta[:7] == pytest.approx([1.0, 11 / 12, 5 / 6, 0.75, 2 / 3, 7 / 12, 0.5]) and beta[12:] == [0.0, 0.0]
    loss = [float(r["policy_loss"]) for r in rows[:12]]
    assert np.mean(loss[-3:]) < np.mean(loss[:3]) - 0.3, loss
    assert all(float(r["imitation_accuracy"]) == 0.0 for r in rows[12:])  # PPO: no labels used
    # the earlier rollouts are trained on again from the second update on, and only while imitating
    replay = [r["replay_accuracy"] for r in rows]
    assert replay[0] == "nan" and all(0.0 <= float(a) <= 1.0 for a in replay[1:12]) and replay[12:] == ["", ""]


def test_av_nav_labels_are_the_shortest_path_actions():
    """AV-NAV's oracle: every action that keeps to a shortest path with the fewest turns; taking
    any of them ends at the goal in the oracle's number of actions."""
    from avgen_policy.waypoint_env import LowLevelEnv
    from avgen_sim.navgraph import STOP

    library = SceneLibrary()
    eps = load_split("val_unheard")[:3]
    env = LowLevelEnv(library, eps, 3, autoreset=False, oracle_labels=True)
    obs = env.reset(eps)
    rng = np.random.default_rng(0)
    active = np.ones(3, dtype=bool)
    steps = np.zeros(3, dtype=int)
    needed = env.core.oracle_actions.copy()  # the oracle's action count, STOP included
    while active.any():
        assert (obs["oracle"][active].any(axis=1)).all()
        assert (obs["oracle"][:, STOP] == (env.core.node == env.core.goal)).all()
        assert (obs["arrival"] == (env.core.distance <= 1.0 + 1e-9)).all()  # the goal node or a neighbour
        actions = np.array([rng.choice(np.flatnonzero(row)) for row in obs["oracle"]])
        obs, _, done, info = env.step(actions, active)
        steps += active
        for m in info.get("metrics", {}).values():
            assert m["success"] and m["spl"] == pytest.approx(1.0)
        active &= ~done
    assert (steps == needed).all()


def test_arrival_weight_trains_and_needs_the_arrival_flags(tmp_path: Path):
    """A run with arrival_weight trains (finite label loss); an update on a rollout without the
    flags says what is missing instead of weighting nothing."""
    eps = load_split("val_unheard")[:2]
    cfg = load_config(
        "av_wan",
        "cpu",
        {
            "ppo": {"num_envs": 2, "num_steps": 4, "updates": 2, "minibatches": 1},
            "imitation": {"updates": 2, "replay": 1, "arrival_weight": 3.0},
            "model": {"hidden": 32},
            "train": {"val_every": 10**6, "val_episodes": 2, "checkpoint_every": 50, "nproc": 1},
        },
    )
    trainer = Trainer(cfg, tmp_path, progress=False, episodes=eps)
    trainer.run()
    rows = list(csv.DictReader((tmp_path / "train.csv").read_text().splitlines()))
    assert len(rows) == 2 and all(np.isfinite(float(r["policy_loss"])) for r in rows)
    rollout = trainer.replay[-1]
    del rollout.obs["arrival"]
    with pytest.raises(ValueError, match="arrival"):
        trainer.ppo.update(rollout, imitate=True)
