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
