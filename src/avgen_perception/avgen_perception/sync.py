"""Pairing observations with the odometry pose they were taken at, by stamp (ROS-free).

The simulator stamps every observation of step k with the same sim time, so pairs match
exactly; a robot's depth camera and odometry run at their own rates, so the nearest odometry
within ``tolerance`` is used. An observation whose pose has not arrived yet waits (at most
``max_pending`` of them; the oldest is dropped first). A jump of more than ``max_jump`` metres
between consecutive odometry poses (a new episode, a relocalisation) is reported, so nodes can
start a new map instead of smearing the old one. :class:`MapFeed` is the whole path from the
subscriptions to the published map of the perception nodes (pairing, duplicates, new maps).
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any, Protocol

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

    def drop_before(self, t: float) -> None:
        """Forget the poses stamped before ``t``."""
        i = bisect.bisect_left(self.stamps, t)
        del self.stamps[:i], self.poses[:i]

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

    def drop_before(self, t: float) -> None:
        """Forget the observations stamped before ``t``."""
        for key in [k for k, (s, _) in self.pending.items() if s < t]:
            del self.pending[key]

    def clear(self) -> None:
        self.pending.clear()


class StampedMap(Protocol):
    """What :class:`MapFeed` needs of a map (OccupancyMap and AcousticMap have it)."""

    def update(self, observation: Any, pose: np.ndarray) -> Any: ...

    def reset(self) -> None: ...


class MapFeed:
    """Stamped observations and odometry into one accumulating map: everything occupancy_node and
    acoustic_node do between their subscriptions and their publisher (ROS-free).

    ``publish(t)`` is called after each integration with the observation's stamp, so every
    published map holds exactly the observations up to its stamp.

    - An observation is integrated with the pose of its stamp once both have arrived (Pairing).
    - A stamp integrated already (the simulator publishing a step again after a lost action, a
      replay resending what a node may have missed) is not integrated twice: the maps average
      revisits, so a second update would change them. If it is the latest stamp, the map is
      published again instead, so whoever missed it gets it.
    - An odometry jump (or time going backwards) starts a new map.
    - :meth:`new_episode`: messages on different topics arrive in no guaranteed order, so the first
      observations of a new episode may be integrated before its announcement on /avgen/episode.
      What is stamped before the episode's start is forgotten and the observations since the start
      (up to ``keep`` of them) are integrated again into a fresh map, so the map is the one a node
      that saw only the new episode builds - the same as a replay of the episode's sensors alone.
    """

    EPS = 1e-6  # s: stamps of one step are equal; this only absorbs float rounding

    def __init__(
        self,
        map_: StampedMap,
        publish: Callable[[float], None],
        tolerance: float = 0.02,
        max_jump: float = 2.0,
        keep: int = 16,
    ) -> None:
        self.map = map_
        self.publish = publish
        self.poses = PoseBuffer(tolerance=tolerance, max_jump=max_jump)
        self.pairing = Pairing(self.poses)
        self.keep = keep
        self.history: list[tuple[float, Any, np.ndarray]] = []  # integrated since the map's reset
        self.integrated: dict[float, None] = {}  # stamps integrated since the reset (insertion order)
        self.oldest: float | None = None  # oldest stamp in the map
        self.latest: float | None = None  # stamp of the last integration
        self.duplicates = 0

    def pose(self, t: float, pose: np.ndarray) -> bool:
        """Odometry at ``t``; returns True if it jumped (a new map was started)."""
        jumped = self.poses.push(t, pose)
        if jumped:
            self._reset()
        for ready in self.pairing.pose_arrived():
            self._integrate(*ready)
        return jumped

    def observation(self, t: float, observation: Any) -> None:
        if t in self.integrated:
            self.duplicates += 1
            if t == self.latest:
                self.publish(t)
            return
        for ready in self.pairing.add(t, observation):
            self._integrate(*ready)

    def new_episode(self, start: float) -> bool:
        """A new episode whose first observations are stamped ``start``; returns True if the map
        held older observations and was rebuilt from those since ``start``."""
        self.poses.drop_before(start - self.poses.tolerance)
        self.pairing.drop_before(start - self.EPS)
        if self.oldest is None or self.oldest >= start - self.EPS:
            return False  # nothing older in the map: it already is the new episode's
        since = [h for h in self.history if h[0] >= start - self.EPS]
        self._reset()
        for entry in since:
            self._integrate(*entry)
        return True

    def clear(self) -> None:
        """Forget everything: a fresh map, no poses, nothing pending."""
        self.poses.clear()
        self.pairing.clear()
        self._reset()

    def _reset(self) -> None:
        self.map.reset()
        self.history.clear()
        self.integrated.clear()
        self.oldest = self.latest = None

    def _integrate(self, t: float, observation: Any, pose: np.ndarray) -> None:
        if t in self.integrated:  # waited for its pose while a copy was integrated
            self.duplicates += 1
            return
        self.map.update(observation, pose)
        self.history.append((t, observation, pose))
        del self.history[: -self.keep]
        self.integrated[t] = None
        while len(self.integrated) > 4 * self.keep:
            del self.integrated[next(iter(self.integrated))]
        self.oldest = t if self.oldest is None else min(self.oldest, t)
        self.latest = t
        self.publish(t)


class EpisodeGate:
    """Which episode a stamp belongs to, from the /avgen/episode statuses (ROS-free).

    The simulator publishes its status first at every step, yet messages on different topics
    arrive in no guaranteed order, so a node can hold the sensors of a new episode's first step
    before it hears of the episode. Nodes whose state is per episode (the planner's waypoint, the
    policy's GRU state) act on a stamp only when :meth:`known` says its episode is known. Without
    statuses (a real robot, a bag without /avgen/episode) every stamp is known at once.
    """

    EPS = 1e-6  # s: the messages of one step carry equal stamps; this absorbs float rounding

    def __init__(self, seconds_per_step: float = 1.0) -> None:
        self.seconds_per_step = seconds_per_step
        self.episode_id: str | None = None
        self.start: float | None = None  # first stamp of the current episode
        self.newest: float | None = None  # newest status stamp

    def status(self, episode_id: str, stamp: float, step: int) -> float | None:
        """Record a status (``step`` actions into its episode); returns the start stamp of a
        newly announced episode, else None."""
        started = None
        if episode_id != self.episode_id:
            self.episode_id = episode_id
            self.start = started = stamp - step * self.seconds_per_step
        self.newest = stamp if self.newest is None else max(self.newest, stamp)
        return started

    def known(self, t: float) -> bool:
        """Whether the episode of stamp ``t`` is known."""
        return self.start is None or (self.newest is not None and self.newest >= t - self.EPS)

    def before_start(self, t: float) -> bool:
        """Whether stamp ``t`` precedes the current episode (data of an earlier one)."""
        return self.start is not None and t < self.start - self.EPS
