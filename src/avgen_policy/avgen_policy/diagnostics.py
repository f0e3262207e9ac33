"""Where an agent's STOP stands: sampled on training episodes, does the policy reach the goal
node, and how likely is STOP there and elsewhere? One decision is a waypoint for AV-WaN / AV-GeN
and one low-level action for AV-NAV; both succeed only by a STOP on the goal node.

A PPO agent whose STOP probability has fallen to ~2e-4 everywhere can never meet the success reward,
however well it approaches the sound; SR alone cannot tell that apart from an agent that never gets
near the goal. This is how the av_wan cpu preset's dead STOP was found (README, Shipped models).
"""

from __future__ import annotations

import numpy as np
import torch

from avgen_policy.builders import build_env, build_library, training_sampler
from avgen_policy.config import AgentConfig
from avgen_policy.networks import RecurrentPolicy


def stop_behaviour(
    policy: RecurrentPolicy, config: AgentConfig, decisions: int = 300, num_envs: int = 8, seed: int = 0
) -> dict:
    """Sample ``policy`` (as in training) for ``decisions`` decisions in each of ``num_envs`` envs on
    training episodes (sampler seed 1000 + ``seed``) and summarise its STOP behaviour."""
    if decisions < 1 or num_envs < 1:
        raise ValueError("decisions and num_envs must be at least 1")
    library = build_library(config)
    env = build_env(
        config, library, training_sampler(config, library, 1000 + seed), num_envs, seed=seed, training=False
    )
    stop = policy.stop_action
    obs = env.reset()
    state = policy.initial_state(num_envs)
    masks = torch.zeros(num_envs)
    generator = torch.Generator().manual_seed(seed)
    p_goal: list[float] = []
    p_else: list[float] = []
    stops_goal = stops_else = 0
    start = env.core.distance.copy()
    closest = np.full(num_envs, np.inf)
    visits = np.zeros(num_envs, dtype=np.int64)
    episodes: list[dict] = []
    policy.eval()
    with torch.no_grad():
        for _ in range(decisions):
            d = env.core.distance.copy()
            logits, _, state, _ = policy({k: torch.as_tensor(v) for k, v in obs.items()}, state, masks)
            probs = torch.softmax(logits, -1)
            actions = torch.multinomial(probs, 1, generator=generator).squeeze(1).numpy()
            at_goal = d == 0
            p_stop = probs[:, stop].numpy()
            p_goal += p_stop[at_goal].tolist()
            p_else += p_stop[~at_goal].tolist()
            stops_goal += int((actions[at_goal] == stop).sum())
            stops_else += int((actions[~at_goal] == stop).sum())
            closest = np.minimum(closest, d)
            visits += at_goal
            obs, _, done, info = env.step(actions)
            masks = torch.as_tensor(1.0 - done.astype(np.float32))
            for e in np.nonzero(done)[0].tolist():
                m = info["metrics"][e]
                episodes.append(
                    {
                        "start": float(start[e]),
                        "closest": float(closest[e]),
                        "goal_visits": int(visits[e]),
                        "success": float(m["success"]),
                        "end": float(m["distance_to_goal"]),
                        "stopped": m["num_actions"] < config.env.max_steps,
                    }
                )
                start[e], closest[e], visits[e] = env.core.distance[e], np.inf, 0

    def mean(values) -> float | None:
        return float(np.mean(values)) if len(values) else None

    return {
        "decisions": decisions * num_envs,
        "decisions_at_goal": len(p_goal),
        "p_stop_at_goal": mean(p_goal),
        "p_stop_elsewhere": mean(p_else),
        "stops_at_goal": stops_goal,
        "stops_elsewhere": stops_else,
        "episodes": len(episodes),
        "episodes_reaching_goal_node": mean([e["goal_visits"] > 0 for e in episodes]),
        "episodes_within_1m": mean([e["closest"] <= 1.0 for e in episodes]),
        "episodes_stopped": mean([e["stopped"] for e in episodes]),
        "sr": mean([e["success"] for e in episodes]),
        "distance_start_m": mean([e["start"] for e in episodes]),
        "distance_closest_m": mean([e["closest"] for e in episodes]),
        "distance_end_m": mean([e["end"] for e in episodes]),
    }
