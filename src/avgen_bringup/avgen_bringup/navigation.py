"""What one FindSound goal knows about its episode (ROS-free; the navigator node's core).

The navigator starts an episode with sim_node's ResetEpisode service and then follows it on
/avgen/episode (EpisodeStatus) and /avgen/waypoint (Waypoint): :class:`EpisodeTracker` turns those
messages into the action's feedback (steps, decisions, distance travelled, current waypoint) and,
once the episode has ended, its result. Statuses of other episodes (a previous one still being
published, say) are ignored.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

STATE_RUNNING = 0
STATE_SUCCEEDED = 1
MAX_REQUEST_IDS = 1024
"""Request ids remembered to count a retry's answer once: twice an episode's 500 steps, so real
episodes count exactly, while a flood of ids (fuzzing, a foreign publisher) keeps about 0.1 MB."""


@dataclass
class Progress:
    steps: int = 0
    decisions: int = 0
    distance_travelled: float = 0.0
    waypoint: tuple[float, float] = (0.0, 0.0)


@dataclass
class Outcome:
    success: bool
    spl: float
    soft_spl: float
    sna: float
    distance_to_goal: float
    actions: int
    collisions: int
    episode_id: str
    reason: str


class EpisodeTracker:
    """Feedback and result of the episode ``episode_id``."""

    def __init__(self, episode_id: str) -> None:
        self.episode_id = episode_id
        self.progress = Progress()
        self.last: Any = None  # the newest EpisodeStatus of this episode
        self._requests: OrderedDict[int, None] = OrderedDict()  # newest last, at most MAX_REQUEST_IDS

    def status(self, msg: Any) -> bool:
        """An EpisodeStatus; returns whether it is news about this episode."""
        if msg.episode_id != self.episode_id:
            return False
        if self.last is not None and msg.step < self.last.step:
            return False  # an older status arriving late
        self.last = msg
        self.progress.steps = int(msg.step)
        self.progress.distance_travelled = float(msg.path_length)
        return True

    def waypoint(self, request_id: int, x: float, y: float) -> None:
        """A waypoint of the policy: one decision per request (a retry's answer counts once)."""
        if self.finished:
            return
        rid = int(request_id)
        if rid in self._requests:
            self._requests.move_to_end(rid)
        else:
            self._requests[rid] = None
            self.progress.decisions += 1
            if len(self._requests) > MAX_REQUEST_IDS:
                self._requests.popitem(last=False)
        self.progress.waypoint = (float(x), float(y))

    @property
    def finished(self) -> bool:
        return self.last is not None and self.last.state != STATE_RUNNING

    def outcome(self, reason: str | None = None) -> Outcome:
        """The result: of the ended episode, or (with ``reason``: canceled, timed out) of where it
        stood when it was stopped."""
        s = self.last
        if s is None:
            return Outcome(False, 0.0, 0.0, 0.0, float("nan"), 0, 0, self.episode_id, reason or "no status received")
        done = self.finished and reason is None
        return Outcome(
            success=bool(done and s.state == STATE_SUCCEEDED),
            spl=float(s.spl) if done else 0.0,
            soft_spl=float(s.soft_spl) if done else 0.0,
            sna=float(s.sna) if done else 0.0,
            distance_to_goal=float(s.distance_to_goal),
            actions=int(s.step),
            collisions=int(s.collisions),
            episode_id=self.episode_id,
            reason=reason if reason is not None else s.reason,
        )


def goal_problem(timeout: float) -> str | None:
    """Why a FindSound goal cannot run as sent (None: it can). The episode it names is checked by
    sim_node's reset, which says why it refuses one; the timeout only the navigator reads: NaN
    used to mean the default silently, Inf a goal that never times out, a negative one the
    default."""
    if not (math.isfinite(timeout) and timeout >= 0):
        return f"timeout must be a finite number of seconds, at least 0 (0: the navigator's default), got {timeout}"
    return None


MAX_WRITERS = 64  # writer GIDs remembered: a restart every episode for a long run, under 2 KB


class RestartWatch:
    """Whether a node was restarted, from two signs of a new process (either suffices):

    - its heartbeats' sequence, which counts from 0 in each process, falls back beyond a late
      delivery (``slack`` beats);
    - a heartbeat writer (DDS endpoint GID, from the ROS graph) appears under its name that was
      not there before. The sequence alone misses a restart that follows a short-lived process:
      of a process killed a few seconds after its own restart, the navigator may have heard only
      its first few beats, and the next process's first heard beat is not below them.
    """

    def __init__(self, slack: int = 4) -> None:
        self.slack = slack
        self._sequence: int | None = None
        self._writers: OrderedDict[bytes, None] = OrderedDict()

    def beat(self, sequence: int) -> bool:
        """A heartbeat of the node: True when it comes from a new process."""
        seq, last = int(sequence), self._sequence
        restarted = last is not None and seq < last - self.slack
        self._sequence = seq if last is None or restarted else max(last, seq)
        return restarted

    def writers(self, gids) -> bool:
        """The node's heartbeat writers in the graph now: True when one is new. Until a first
        writer is known, writers are only learned: the node's first writer is its start, or an
        endpoint discovered after its services, not a restart."""
        now = [bytes(g) for g in gids]
        known = self._writers
        if not known:
            self._writers = OrderedDict.fromkeys(now)
            return False
        new = [g for g in now if g not in known]
        for g in new:
            known[g] = None
            if len(known) > MAX_WRITERS:
                known.popitem(last=False)
        return bool(new)
