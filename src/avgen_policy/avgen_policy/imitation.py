"""Imitation of the geodesic oracle: a DAgger warm start before PPO (the cpu recipe).

Pure PPO from scratch reached 3 % of the thesis' 7.5 M decisions on 2 cores, with one of 81
waypoints right and a scalar return per episode as the only signal. The oracle names the right
choices at every decision for free (AV-WaN / AV-GeN: the waypoints nearest the goal,
:meth:`WaypointEnv.oracle_targets`; AV-NAV: the actions on a shortest path,
:meth:`BatchedNavEnv.oracle_action_sets`), so the first ``updates`` updates of a run learn from it
instead (Ross et al. 2011, DAgger):

- the rollout's actions are the oracle's with probability ``beta`` (a random one of its ties),
  else the policy's own sample; ``beta`` falls linearly from ``beta_start`` to ``beta_end`` over
  ``beta_updates``, so the policy learns to recover from the states its own mistakes lead to;
- the update is PPO's, with the clipped surrogate replaced by :func:`imitation_loss` on the
  oracle's choices at every visited state (value, entropy and AFSO terms unchanged), so the value
  head is trained on the same returns and PPO can take over from it;
- the last ``replay`` rollouts are trained on again after each update (the label loss only, one
  pass each): a bounded version of DAgger's aggregated data set. Simulation costs about 40 times
  what the network's pass over a rollout costs, so reusing the labels is nearly free. They are
  not checkpointed: a resumed run starts with none.

The policy sees only what it sees in evaluation: the oracle's privileged knowledge (the true
graph and goal) reaches it through the labels alone.
"""

from __future__ import annotations

import numpy as np
import torch


def imitation_loss(
    logits: torch.Tensor, targets: torch.Tensor, weights: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """(loss, accuracy) of imitating a teacher that names a *set* of equally good actions.

    ``targets`` (..., A) bool marks the teacher's choices (many waypoints tie on geodesic
    distance). The loss is the negative log of the probability the policy gives the whole set,
    so any split of the mass among tied choices is optimal (a single hard label among ties is
    noise). ``weights`` (...) make it a weighted mean over samples (``arrival_weight``).
    Accuracy: the share of samples whose most likely action is in the set (unweighted)."""
    targets = targets.bool()
    inside = torch.logsumexp(logits.masked_fill(~targets, float("-inf")), dim=-1)
    nll = torch.logsumexp(logits, dim=-1) - inside
    loss = nll.mean() if weights is None else (nll * weights).sum() / weights.sum().clamp_min(1e-8)
    accuracy = targets.gather(-1, logits.argmax(dim=-1, keepdim=True)).float().mean()
    return loss, accuracy


def mix_actions(
    actions: np.ndarray, targets: np.ndarray, beta: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """DAgger's mixture: each env's action is a random one of the oracle's ``targets`` (E, A)
    with probability ``beta``, else the policy's. Returns (actions, taken_from_oracle)."""
    actions = np.array(actions, dtype=np.int64, copy=True)
    oracle = rng.random(len(actions)) < beta
    for e in np.flatnonzero(oracle).tolist():
        actions[e] = rng.choice(np.flatnonzero(targets[e]))
    return actions, oracle
