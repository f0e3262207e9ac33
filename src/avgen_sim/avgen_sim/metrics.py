"""Navigation metrics (Anderson et al. 2018; SoundSpaces / AV-WaN), vectorised over episodes.

- SR:      success (STOP at the goal node) as 0 / 1.
- SPL:     S * l / max(l, p), l = geodesic start-goal distance, p = path length travelled.
- SNA:     S * n* / max(n*, n), n* = fewest actions that reach the goal and STOP (turns count),
           n = actions taken (STOP included).
- softSPL: max(0, 1 - d_T / l) * l / max(l, p), d_T = geodesic distance to the goal at the end.
- distance to goal: d_T [m].
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


def spl(success, shortest, path):
    success, shortest, path = (np.asarray(v, dtype=np.float64) for v in (success, shortest, path))
    return success * shortest / np.maximum(np.maximum(shortest, path), 1e-12)


def sna(success, oracle_actions, actions):
    success, n_star, n = (np.asarray(v, dtype=np.float64) for v in (success, oracle_actions, actions))
    return success * n_star / np.maximum(np.maximum(n_star, n), 1e-12)


def soft_spl(distance_to_goal, shortest, path):
    d, shortest, path = (np.asarray(v, dtype=np.float64) for v in (distance_to_goal, shortest, path))
    soft_success = np.maximum(0.0, 1.0 - d / np.maximum(shortest, 1e-12))
    return soft_success * shortest / np.maximum(np.maximum(shortest, path), 1e-12)


@dataclass(frozen=True)
class EpisodeMetrics:
    success: float
    spl: float
    soft_spl: float
    sna: float
    distance_to_goal: float
    num_actions: int
    path_length: float
    collisions: int
    geodesic_start: float
    oracle_actions: int

    def as_dict(self) -> dict:
        return asdict(self)


def episode_metrics(
    success: bool,
    geodesic_start: float,
    path_length: float,
    distance_to_goal: float,
    num_actions: int,
    oracle_actions: int,
    collisions: int = 0,
) -> EpisodeMetrics:
    s = float(bool(success))
    return EpisodeMetrics(
        success=s,
        spl=float(spl(s, geodesic_start, path_length)),
        soft_spl=float(soft_spl(distance_to_goal, geodesic_start, path_length)),
        sna=float(sna(s, oracle_actions, num_actions)),
        distance_to_goal=float(distance_to_goal),
        num_actions=int(num_actions),
        path_length=float(path_length),
        collisions=int(collisions),
        geodesic_start=float(geodesic_start),
        oracle_actions=int(oracle_actions),
    )
