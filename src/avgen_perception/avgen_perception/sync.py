"""Pairing observations with the odometry pose they were taken at, by stamp (ROS-free).

The simulator stamps every observation of step k with the same sim time, so pairs match
exactly; a robot's depth camera and odometry run at their own rates, so the nearest odometry
within ``tolerance`` is used. An observation whose pose has not arrived yet waits (at most
``max_pending`` of them; the oldest is dropped first). A jump of more than ``max_jump`` metres
between consecutive odometry poses (a new episode, a relocalisation) is reported, so nodes can
start a new map instead of smearing the old one.
"""

from __future__ import annotations

import bisect
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class PoseBuffer:
    tolerance: float = 0.02  # s
    history: float = 5.0  # s of odometry kept
    max_jump: float = 2.0  # m between consecutive poses
    stamps: list[float] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)

    def push(self, t: float, pose: np.ndarray) -> bool:
        """Add a pose; returns True if it jumped away from the previous one (or time went back)."""
        pose = np.asarray(pose, dtype=np.float64)
        jumped = False
        if self.stamps:
            if t < self.stamps[-1] - self.tolerance:
                jumped = True  # time went backwards: a new run (bag loop, sim restart)
            elif np.hypot(*(pose[:2] - self.poses[-1][:2])) > self.max_jump:
                jumped = True
        if jumped:
            self.clear()
        i = bisect.bisect_right(self.stamps, t)
        self.stamps.insert(i, t)
        self.poses.insert(i, pose)
        while self.stamps and self.stamps[-1] - self.stamps[0] > self.history:
            self.stamps.pop(0)
            self.poses.pop(0)
        return jumped

    def lookup(self, t: float) -> np.ndarray | None:
        """The pose nearest in time to ``t`` within tolerance, else None."""
        if not self.stamps:
            return None
        i = bisect.bisect_left(self.stamps, t)
        near = [j for j in (i - 1, i) if 0 <= j < len(self.stamps) and abs(self.stamps[j] - t) <= self.tolerance]
        if not near:
            return None
        return self.poses[min(near, key=lambda j: abs(self.stamps[j] - t))]

    def newest(self) -> float | None:
        return self.stamps[-1] if self.stamps else None

    def clear(self) -> None:
        self.stamps.clear()
        self.poses.clear()


class Pairing:
    """Observations waiting for their pose. ``add`` and ``pose_arrived`` return the
    (stamp, observation, pose) triples that became complete, oldest first."""

    def __init__(self, poses: PoseBuffer, max_pending: int = 8) -> None:
        self.poses = poses
        self.max_pending = max_pending
        self.pending: dict[Hashable, tuple[float, Any]] = {}
        self.dropped = 0

    def add(self, t: float, observation: Any) -> list[tuple[float, Any, np.ndarray]]:
        pose = self.poses.lookup(t)
        if pose is not None:
            return [(t, observation, pose)]
        newest = self.poses.newest()
        if newest is not None and newest > t + self.poses.tolerance and self.poses.stamps[0] <= t:
            self.dropped += 1  # odometry has moved past this stamp without a match: never will
            return []
        self.pending[t] = (t, observation)
        while len(self.pending) > self.max_pending:
            del self.pending[min(self.pending)]
            self.dropped += 1
        return []

    def pose_arrived(self) -> list[tuple[float, Any, np.ndarray]]:
        ready = []
        for key in sorted(self.pending):
            t, obs = self.pending[key]
            pose = self.poses.lookup(t)
            if pose is not None:
                ready.append((t, obs, pose))
                del self.pending[key]
        return ready

    def clear(self) -> None:
        self.pending.clear()
