"""Pairing observations with the odometry pose they were taken at, by stamp (ROS-free).

The simulator stamps every observation of step k with the same sim time, so pairs match
exactly; a robot's depth camera and odometry run at their own rates, so the nearest odometry
within ``tolerance`` is used. An observation whose pose has not arrived yet waits (at most
``max_pending`` of them; the oldest is dropped first). A jump of more than ``max_jump`` metres
between consecutive odometry poses (a new episode, a relocalisation) is reported, so nodes can
start a new map instead of smearing the old one. :class:`MapFeed` is the whole path from the
subscriptions to the published map of the perception nodes (pairing, duplicates, new maps);
:class:`EpisodeGate` tells which episode a stamp belongs to; :class:`DecisionSync` is when the
policy node decides, and on what.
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
    max_poses: int = 1024  # poses kept whatever their stamps (100 Hz odometry over the history; ~0.15 MB)
    stamps: list[float] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)

    def push(self, t: float, pose: np.ndarray) -> bool:
        """Add a pose; returns True if it jumped away from the previous one (or time went back).

        A pose of a stamp strictly between two kept ones, at none of the kept stamps and near
        its neighbours, is a late message (delivered out of order): it is filed in order. Any
        other step back in time is a new run (a bag that loops, a restarted sim: its first
        stamps are ones already kept, at the same odom origin, so they cannot be told from
        repeats and must not be taken for them)."""
        pose = np.asarray(pose, dtype=np.float64)
        jumped = False
        if self.stamps:
            if t < self.stamps[-1] - self.tolerance:
                i = bisect.bisect_left(self.stamps, t)  # stamps[i - 1] < t <= stamps[i]
                late = (
                    0 < i < len(self.stamps)
                    and t - self.stamps[i - 1] > self.tolerance
                    and self.stamps[i] - t > self.tolerance
                    and max(np.hypot(*(pose[:2] - self.poses[j][:2])) for j in (i - 1, i)) <= self.max_jump
                )
                jumped = not late
            elif np.hypot(*(pose[:2] - self.poses[-1][:2])) > self.max_jump:
                jumped = True
        if jumped:
            self.clear()
        i = bisect.bisect_right(self.stamps, t)
        self.stamps.insert(i, t)
        self.poses.insert(i, pose)
        while self.stamps and (self.stamps[-1] - self.stamps[0] > self.history or len(self.stamps) > self.max_poses):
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

    def drop_after(self, t: float) -> None:
        """Forget the poses stamped after ``t`` (of a clock that was restarted)."""
        i = bisect.bisect_right(self.stamps, t)
        del self.stamps[i:], self.poses[i:]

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

    def drop_after(self, t: float) -> None:
        """Forget the observations stamped after ``t`` (of a clock that was restarted)."""
        for key in [k for k, (s, _) in self.pending.items() if s > t]:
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

    The simulator publishes its status first at an episode's first step, yet messages on different
    topics arrive in no guaranteed order, so a node can hold the sensors of a new episode's first
    step before it hears of the episode. Nodes whose state is per episode (the planner's waypoint,
    the policy's GRU state) act on a stamp only when :meth:`known` says its episode is known.
    Without statuses (a real robot, a bag without /avgen/episode) every stamp is known at once.
    """

    EPS = 1e-6  # s: the messages of one step carry equal stamps; this absorbs float rounding

    def __init__(self, seconds_per_step: float = 1.0) -> None:
        self.seconds_per_step = seconds_per_step
        self.episode_id: str | None = None
        self.start: float | None = None  # first stamp of the current episode
        self.newest: float | None = None  # newest status stamp
        self.restarts = 0  # times the status stamps went back: a restarted simulator, a bag played again

    def went_back(self, stamp: float) -> bool:
        """Whether a status of ``stamp`` is earlier than the newest one: statuses come in order
        on their one topic, so the clock was restarted (a new simulator, a bag played again)."""
        return self.newest is not None and stamp < self.newest - self.EPS

    def status(self, episode_id: str, stamp: float, step: int) -> float | None:
        """Record a status (``step`` actions into its episode); returns the start stamp of a
        newly announced episode, else None. A status earlier than the newest starts a new run,
        even with the same episode id: what was stamped before it is of another clock."""
        started = None
        back = self.went_back(stamp)
        if episode_id != self.episode_id or back:
            self.episode_id = episode_id
            self.start = started = stamp - step * self.seconds_per_step
        if back:
            self.restarts += 1
            self.newest = stamp
        self.newest = stamp if self.newest is None else max(self.newest, stamp)
        return started

    def known(self, t: float) -> bool:
        """Whether the episode of stamp ``t`` is known."""
        return self.start is None or (self.newest is not None and self.newest >= t - self.EPS)

    def before_start(self, t: float) -> bool:
        """Whether stamp ``t`` precedes the current episode (data of an earlier one)."""
        return self.start is not None and t < self.start - self.EPS


WAYPOINT_INPUTS = ("audio", "odom", "occupancy", "acoustic")  # what an AV-WaN / AV-GeN decision reads
ACTION_INPUTS = ("audio", "depth")  # what an AV-NAV decision reads


@dataclass
class Decision:
    """A decision whose inputs are all in: ``inputs[name]`` of stamp ``stamp``; for a waypoint
    decision also the request it answers."""

    stamp: float
    inputs: dict[str, Any]
    request_id: int | None = None
    request: Any = None


@dataclass
class Repeat:
    """An answer given before, to publish again (its message was lost, not the decision)."""

    answer: Any


class DecisionSync:
    """When the policy decides, and on what (ROS-free; policy_node's sync logic).

    The inputs of one decision are the messages of one stamp: it is made only once every input of
    that stamp has arrived and its episode is known (:class:`EpisodeGate`), so the policy never
    decides on stale or mixed data, and its GRU state is reset before the first decision of a new
    episode. Waypoint agents decide when the planner asks (one pending request); a repeated
    request (the planner's retry) gets the cached answer again. AV-NAV decides on every step;
    a step published again (the sim's republish) gets its action again. Inputs older than
    ``keep_s`` before the newest of their stream are forgotten, and past ``max_stamps`` stamps a
    stream (and the cached answers) forget their oldest: stamps all within ``keep_s`` of each other
    (fuzzing, time going backwards) must not grow memory; a new episode forgets only what is
    stamped before its start (what of it arrived early is kept)."""

    MAX_STAMPS = 32
    """Stamps kept per input stream and of cached answers: at one step a second ``keep_s`` holds
    about 6; 32 steps of audio (128 KB), occupancy grid (160 KB) and acoustic map (40 KB) are 10 MB."""

    def __init__(self, waypoints: bool, keep_s: float = 5.0, max_stamps: int = MAX_STAMPS) -> None:
        self.waypoints = waypoints
        self.keep_s = keep_s
        self.max_stamps = max_stamps
        self.streams: dict[str, dict[float, Any]] = {n: {} for n in (WAYPOINT_INPUTS if waypoints else ACTION_INPUTS)}
        self.gate = EpisodeGate()
        self.pending: tuple[int, float, Any] | None = None  # (request id, stamp, request)
        self.answers: dict[tuple[int, float], Any] = {}  # (request id, stamp) -> answer
        self.actions: dict[float, Any] = {}  # stamp -> answer (AV-NAV: the latest step only)
        self.first_decision: float | None = None  # stamp of the first decision since the last reset

    def add(self, name: str, t: float, value: Any) -> list[Decision | Repeat]:
        """An input of stamp ``t`` arrived."""
        stream = self.streams[name]
        again = t in stream
        stream[t] = value
        for old in [k for k in stream if k < t - self.keep_s]:
            del stream[old]
        _keep_newest(stream, self.max_stamps)
        if self.waypoints:
            return self._waypoint()
        if t in self.actions:
            return [Repeat(self.actions[t])] if again else []
        return self._action(t)

    def drop(self, name: str, t: float) -> None:
        """Forget an input the node found unusable (a later copy of that stamp may replace it)."""
        self.streams[name].pop(t, None)

    def episode(self, episode_id: str, t: float, step: int) -> tuple[bool, list[Decision | Repeat]]:
        """An /avgen/episode status: (whether the policy's memory must be reset, what is now ready).

        A new episode resets the memory unless every decision since the last reset was already on
        a stamp of this episode: before the first status arrives every stamp counts as known, so
        a node that joined late may have decided on the new episode's first steps already. A
        status whose stamp went back (a restarted simulator) always resets, and forgets every
        input, request and answer stamped after it too: they are of the run that ended, and would
        otherwise be mixed into the new run's decisions once its clock reaches their stamps."""
        back = self.gate.went_back(t)
        start = self.gate.status(episode_id, t, step)
        reset = False
        if start is not None:
            reset = back or self.first_decision is None or self.gate.before_start(self.first_decision)
            if reset:
                self.first_decision = None

            def gone(k: float) -> bool:
                return self.gate.before_start(k) or (back and k > t + EpisodeGate.EPS)

            if self.pending is not None and gone(self.pending[1]):
                self.pending = None
            self.answers = {k: v for k, v in self.answers.items() if not gone(k[1])}
            self.actions = {k: v for k, v in self.actions.items() if not gone(k)}
            for stream in self.streams.values():
                for stamp in [k for k in stream if gone(k)]:
                    del stream[stamp]
        return reset, self._waypoint() if self.waypoints else self._action(t)

    def request(self, request_id: int, t: float, request: Any) -> list[Decision | Repeat]:
        """The planner asks for a waypoint for stamp ``t``."""
        answered = self.answers.get((request_id, t))
        if answered is not None:
            return [Repeat(answered)]
        self.pending = (request_id, t, request)
        return self._waypoint()

    def is_pending(self, request_id: int, t: float) -> bool:
        """Whether this request is the one waiting (so a copy of it is the planner asking again)."""
        return self.pending is not None and self.pending[:2] == (request_id, t)

    def waiting_for(self) -> list[str]:
        """What the pending request still waits for (empty: nothing pending, or it is ready): the
        inputs of its stamp that have not arrived, and the episode status when its episode is
        unknown. A node says so when the planner asks again, so a lost hop is named, not silent."""
        if self.pending is None:
            return []
        t = self.pending[1]
        missing = [name for name, stream in self.streams.items() if t not in stream]
        if not self.gate.known(t):
            missing.append("/avgen/episode")
        return missing

    def answered(self, decision: Decision, answer: Any) -> None:
        """The node made ``decision`` and publishes ``answer``: cache it for repeats."""
        t = decision.stamp
        if self.first_decision is None:
            self.first_decision = t
        if self.waypoints:
            self.answers[(decision.request_id, t)] = answer
            for key in [k for k in self.answers if k[1] < t - self.keep_s]:
                del self.answers[key]
            _keep_newest(self.answers, self.max_stamps, key=lambda k: k[1])
            self.pending = None
        else:
            self.actions = {t: answer}

    def _waypoint(self) -> list[Decision | Repeat]:
        if self.pending is None:
            return []
        request_id, t, request = self.pending
        if not all(t in s for s in self.streams.values()) or not self.gate.known(t):
            return []  # not everything of that step has arrived yet
        return [Decision(t, {n: s[t] for n, s in self.streams.items()}, request_id, request)]

    def _action(self, t: float) -> list[Decision | Repeat]:
        if t in self.actions or not all(t in s for s in self.streams.values()) or not self.gate.known(t):
            return []
        return [Decision(t, {n: s[t] for n, s in self.streams.items()})]


def _keep_newest(entries: dict, limit: int, key: Callable[[Any], float] = float) -> None:
    """Forget the entries of the oldest stamps (``key`` of a dict key) beyond ``limit``."""
    if len(entries) > limit:
        for old in sorted(entries, key=key)[: len(entries) - limit]:
            del entries[old]


class StepSync:
    """When the planner acts on a step, and with which map and pose (ROS-free; planner_node's
    sync logic).

    An occupancy grid is paired with the odometry pose of its stamp (:class:`Pairing`); a paired
    step is acted on only once its episode is known (:class:`EpisodeGate`), else it waits (the
    newest one) for its status. A new episode forgets the poses and grids stamped before its
    start, and tells the caller to reset its waypoint unless the last step it acted on already
    belongs to the new episode (a planner that joined late)."""

    def __init__(self, tolerance: float = 0.02, max_jump: float = 2.0) -> None:
        self.poses = PoseBuffer(tolerance=tolerance, max_jump=max_jump)
        self.pairing = Pairing(self.poses)
        self.gate = EpisodeGate()
        self.deferred: tuple[float, Any, np.ndarray] | None = None

    def _gated(self, steps: list[tuple[float, Any, np.ndarray]]) -> list[tuple[float, Any, np.ndarray]]:
        ready = []
        for step in steps:
            if self.gate.known(step[0]):
                ready.append(step)
            else:
                self.deferred = step  # the episode of this stamp is not known yet: wait for it
        return ready

    def odom(self, t: float, pose: np.ndarray) -> tuple[bool, list[tuple[float, Any, np.ndarray]]]:
        """An odometry pose: (whether it jumped, the steps now ready). A jump starts a new run: a
        step of the old one still waiting for its status is dropped (it was released whenever a
        status of its stamp came, however much later: one far in the future then made the planner
        take every real step for a stale one)."""
        jumped = self.poses.push(t, pose)
        if jumped:
            self.deferred = None
        return jumped, self._gated(self.pairing.pose_arrived())

    def grid(self, t: float, occupancy: Any) -> list[tuple[float, Any, np.ndarray]]:
        """An occupancy grid of stamp ``t``: the steps now ready."""
        return self._gated(self.pairing.add(t, occupancy))

    def episode(
        self, episode_id: str, t: float, step: int, last_acted: float | None
    ) -> tuple[bool, list[tuple[float, Any, np.ndarray]]]:
        """An /avgen/episode status: (whether the caller must reset, the steps now ready);
        ``last_acted`` is the stamp of the last step the caller acted on."""
        back = self.gate.went_back(t)
        start = self.gate.status(episode_id, t, step)
        reset = False
        if start is not None:

            def gone(k: float) -> bool:  # before the new episode, or of the run whose clock ended (back)
                return self.gate.before_start(k) or (back and k > t + EpisodeGate.EPS)

            reset = back or last_acted is None or gone(last_acted)
            self.poses.drop_before(start - self.poses.tolerance)
            self.pairing.drop_before(start - EpisodeGate.EPS)
            if back:
                self.poses.drop_after(t + self.poses.tolerance)
                self.pairing.drop_after(t + EpisodeGate.EPS)
            if self.deferred is not None and gone(self.deferred[0]):
                self.deferred = None
        ready = []
        if self.deferred is not None and self.gate.known(self.deferred[0]):
            ready, self.deferred = [self.deferred], None
        return reset, ready
