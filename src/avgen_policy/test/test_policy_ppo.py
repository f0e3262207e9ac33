"""PPO pieces against hand computations; GRU state resets; action masking."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from avgen_policy.agent import Agent
from avgen_policy.config import ModelConfig, PPOConfig
from avgen_policy.networks import STOP_INDEX, AVNav, AVWaN
from avgen_policy.ppo import PPO, Rollout, explained_variance, gae, ppo_losses

SMALL = ModelConfig(hidden=16, map_size=48, audio_channels=(4, 4, 4))


def test_gae_matches_a_hand_computation():
    gamma, lam = 0.9, 0.8
    rewards = np.array([[1.0], [0.0], [2.0]])
    values = np.array([[0.5], [0.2], [0.1], [0.7]])  # the last is the bootstrap
    dones = np.array([[0.0], [1.0], [0.0]])  # episode ends after step 1
    # deltas: t2 = 2 + 0.9*0.7 - 0.1 = 2.53; t1 = 0 + 0 - 0.2 = -0.2 (done); t0 = 1 + 0.9*0.2 - 0.5 = 0.68
    a2 = 2.53
    a1 = -0.2  # the done cuts the recursion
    a0 = 0.68 + gamma * lam * a1
    adv, ret = gae(rewards, values, dones, gamma, lam)
    assert adv[:, 0] == pytest.approx([a0, a1, a2], abs=1e-6)
    assert ret[:, 0] == pytest.approx([a0 + 0.5, a1 + 0.2, a2 + 0.1], abs=1e-6)


def test_explained_variance_by_hand():
    returns = np.array([[1.0, 2.0], [3.0, 4.0]])  # Var = 1.25
    assert explained_variance(returns, returns) == 1.0  # perfect values
    assert explained_variance(np.full((2, 2), 2.5), returns) == 0.0  # the mean return: explains nothing
    # errors (0.5, -0.5, 0.5, -0.5): Var 0.25 -> 1 - 0.25 / 1.25
    values = returns + np.array([[-0.5, 0.5], [-0.5, 0.5]])
    assert explained_variance(values, returns) == pytest.approx(0.8)
    assert explained_variance(-returns, returns) == pytest.approx(1 - 5.0 / 1.25)  # worse than the mean: negative
    assert np.isnan(explained_variance(np.array([0.0, 1.0]), np.array([2.0, 2.0])))  # returns do not vary
    assert isinstance(explained_variance(values.astype(np.float32), returns.astype(np.float32)), float)


def test_clipped_surrogate_and_value_loss_by_hand():
    old = torch.log(torch.tensor([0.5, 0.5]))
    new = torch.log(torch.tensor([0.8, 0.2]))  # ratios 1.6 and 0.4
    adv = torch.tensor([1.0, -1.0])
    values = torch.tensor([1.0, 0.0])
    old_values = torch.tensor([0.0, 0.0])
    returns = torch.tensor([2.0, 1.0])
    clip = 0.2
    policy_loss, value_loss = ppo_losses(new, old, adv, values, old_values, returns, clip)
    # min(1.6 * 1, 1.2 * 1) = 1.2 ; min(0.4 * -1, 0.8 * -1) = -0.8 -> loss = -(1.2 - 0.8) / 2
    assert float(policy_loss) == pytest.approx(-(1.2 - 0.8) / 2)
    # v=1 clipped to 0.2: max((1-2)^2, (0.2-2)^2) = 3.24 ; v=0: max(1, 1) = 1 -> 0.5 * mean
    assert float(value_loss) == pytest.approx(0.5 * (3.24 + 1.0) / 2)
    _, unclipped = ppo_losses(new, old, adv, values, old_values, returns, clip, clipped_value_loss=False)
    assert float(unclipped) == pytest.approx(0.5 * (1.0 + 1.0) / 2)


def waypoint_obs(batch: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
    return {
        "spectrogram": torch.from_numpy(rng.random((batch, 65, 26, 2), dtype=np.float32)),
        "occupancy": torch.from_numpy(rng.random((batch, 2, 48, 48), dtype=np.float32)),
        "acoustic": torch.from_numpy(rng.random((batch, 20, 20), dtype=np.float32) * 1e-3),
        "navigable": torch.ones(batch, 81, dtype=torch.bool),
    }


# (step, env) pairs where an episode starts, on top of step 0 of every env: one mid-rollout start;
# none; starts on consecutive steps, in two envs at once and on the last step
RESET_PATTERNS = [[(3, 1)], [], [(1, 0), (2, 0), (2, 2), (5, 1)]]


@pytest.mark.parametrize("starts", RESET_PATTERNS, ids=["one", "none", "many"])
def test_hidden_state_is_reset_at_episode_boundaries(starts):
    torch.manual_seed(0)
    policy = AVWaN(SMALL)
    rng = np.random.default_rng(0)
    T, B = 6, 3
    obs = {k: torch.stack([v] * T) for k, v in waypoint_obs(B, rng).items()}
    obs["spectrogram"] = torch.from_numpy(rng.random((T, B, 65, 26, 2), dtype=np.float32))
    masks = torch.ones(T, B)
    masks[0] = 0.0
    for t, env in starts:
        masks[t, env] = 0.0
    state0 = torch.randn(1, B, 16)  # garbage from before: must not matter at masked steps
    logits, values, _ = policy.forward_sequence(obs, state0, masks)
    # Step by step, resetting by hand, gives the same outputs.
    state = torch.zeros(1, B, 16)
    for t in range(T):
        step_obs = {k: v[t] for k, v in obs.items()}
        lt, vt, state, _ = policy(step_obs, state, masks[t])
        assert torch.allclose(lt, logits[t], atol=1e-5) and torch.allclose(vt, values[t], atol=1e-5)
    if starts != [(3, 1)]:
        return
    # After the reset, env 1 behaves exactly as a fresh episode fed the same observations.
    fresh_obs = {k: v[3:, 1:2] for k, v in obs.items()}
    fresh_masks = torch.ones(T - 3, 1)
    fresh_masks[0] = 0.0
    fresh_logits, _, _ = policy.forward_sequence(fresh_obs, torch.randn(1, 1, 16), fresh_masks)
    assert torch.allclose(fresh_logits[:, 0], logits[3:, 1], atol=1e-5)


def test_masked_waypoints_are_never_chosen():
    torch.manual_seed(1)
    policy = AVWaN(SMALL)
    rng = np.random.default_rng(1)
    B = 16
    obs = {k: v.numpy() for k, v in waypoint_obs(B, rng).items()}
    navigable = rng.random((B, 81)) < 0.15
    navigable[:, STOP_INDEX] = True
    obs["navigable"] = navigable
    agent = Agent(policy, B, deterministic=False, seed=0)
    for _ in range(200):
        actions, log_probs, _ = agent.act(obs)
        assert navigable[np.arange(B), actions].all()
        assert np.isfinite(log_probs).all()
    greedy = Agent(policy, B, deterministic=True)
    actions, _, _ = greedy.act(obs)
    assert navigable[np.arange(B), actions].all()


def test_av_nav_acts_over_four_low_level_actions():
    policy = AVNav(ModelConfig(hidden=16, audio_channels=(4, 4, 4)))
    obs = {
        "spectrogram": np.zeros((2, 65, 26, 2), np.float32),
        "depth": np.full((2, 128, 128, 1), np.inf, np.float32),
    }  # REP-118 +inf: far, not NaN
    actions, log_probs, values = Agent(policy, 2).act(obs)
    assert set(actions.tolist()) <= {0, 1, 2, 3} and np.isfinite(values).all() and np.isfinite(log_probs).all()


def test_config_rejects_indivisible_minibatches():
    with pytest.raises(ValueError, match="divisible"):
        PPOConfig(num_envs=5, minibatches=2)


@pytest.mark.parametrize("stop_bias", [-1.5, -12.0])
def test_update_reports_the_stop_probability_of_the_rollout(stop_bias):
    """stop_prob is the mean softmax probability of STOP over the rollout's samples, as the
    policy gives it before the update: tiny when STOP has died, whatever SR says."""
    torch.manual_seed(2)
    policy = AVWaN(ModelConfig(hidden=16, map_size=48, audio_channels=(4, 4, 4), stop_bias=stop_bias))
    rng = np.random.default_rng(2)
    T, E = 4, 2
    rollout = Rollout(T, E, 16)
    first = {k: v.numpy() for k, v in waypoint_obs(E, rng).items()}
    navigable = rng.random((E, 81)) < 0.3
    navigable[:, STOP_INDEX] = True
    first["navigable"] = navigable
    rollout.start(first, torch.zeros(1, E, 16), np.zeros(E, np.float32))
    for _ in range(T):
        step = {k: v.numpy() for k, v in waypoint_obs(E, rng).items()}
        step["navigable"] = navigable
        rollout.add(np.full(E, STOP_INDEX), np.zeros(E), np.zeros(E), np.ones(E), np.zeros(E), step)
    obs = {k: torch.from_numpy(v[:T]) for k, v in rollout.obs.items()}
    with torch.no_grad():
        logits, _, _ = policy.forward_sequence(obs, rollout.state0, torch.from_numpy(rollout.masks[:T]))
    expected = float(torch.softmax(logits, -1)[..., STOP_INDEX].mean())
    cfg = PPOConfig(num_envs=E, num_steps=T, epochs=1, minibatches=1)
    stats = PPO(policy, cfg).update(rollout)
    assert stats["stop_prob"] == pytest.approx(expected, rel=1e-5)
    # the explained variance of the update's batch: values all 0 here explain nothing of the returns
    _, returns = gae(rollout.rewards, rollout.values, rollout.dones, cfg.gamma, cfg.gae_lambda)
    assert np.var(returns) > 0
    assert stats["explained_variance"] == explained_variance(rollout.values[:T], returns)
    assert stats["explained_variance"] == pytest.approx(0.0, abs=1e-9)
    if stop_bias == -12.0:
        assert stats["stop_prob"] < 1e-5
    else:
        assert 1e-3 < stats["stop_prob"] < 0.1
