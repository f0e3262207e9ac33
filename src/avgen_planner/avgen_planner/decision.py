"""The planner node's logic, ROS-free: when to act, when to ask the policy for a waypoint.

Each step (an occupancy map and a pose with the same stamp) the loop either executes the active
waypoint's next action, or - at the start of an episode, when the waypoint was reached, after
``max_actions`` actions, or when it became unreachable - asks for a decision and waits for the
waypoint that answers that request id. A request left unanswered for ``retry_after`` seconds is
sent again (same id, reason RETRY), so a lost message never stalls the loop. The same stamp
seen twice (the simulator re-publishing after a timeout) gets the same answer again; older
stamps are ignored (no acting on stale data) - unless the same older step comes again
``retry_after`` seconds after it first came: its sender is still at that step, so the newer one
acted on was not of this run (a mis-stamped or forged message a few seconds ahead, which made the
planner ignore every real step until sim time caught up: in lockstep with the simulator, never),
and the loop starts over from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from avgen_common.errors import MessageError
from avgen_perception.occupancy import OccupancyMap
from avgen_planner.planner import STOP_INDEX, PlannerConfig, PlanStatus, WaypointPlanner

REASON_EPISODE_START, REASON_REACHED, REASON_MAX_ACTIONS, REASON_UNREACHABLE, REASON_RETRY = 0, 1, 2, 3, 4
_REASON_OF = {
    PlanStatus.REACHED: REASON_REACHED,
    PlanStatus.MAX_ACTIONS: REASON_MAX_ACTIONS,
    PlanStatus.UNREACHABLE: REASON_UNREACHABLE,
}


@dataclass(frozen=True)
class DecisionConfig:
    retry_after: float = 2.0  # s (wall clock) before a decision request is sent again


@dataclass
class Request:
    request_id: int
    stamp: float
    reason: int
    navigable: np.ndarray  # (81,) bool
    pose: np.ndarray


@dataclass
class Output:
    action: int | None = None  # a DiscreteAction for ``stamp``
    request: Request | None = None  # a DecisionRequest to publish
    stamp: float | None = None
    path: np.ndarray | None = None  # (K, 2) odom positions of the planned path
    note: str = ""
    warning: str = ""  # for the log (rate-limited by the node)


@dataclass
class DecisionLoop:
    planner_config: PlannerConfig = field(default_factory=PlannerConfig)
    config: DecisionConfig = field(default_factory=DecisionConfig)

    def __post_init__(self) -> None:
        self.planner = WaypointPlanner(self.planner_config)
        self.reset()

    def configure(self, planner_config: PlannerConfig | None = None, config: DecisionConfig | None = None) -> None:
        """New settings while running (``ros2 param set``): the planner's from its next step on
        (see :meth:`WaypointPlanner.configure`), including the navigability mask of the next
        request; ``retry_after`` from the next timer check."""
        if planner_config is not None:
            self.planner_config = planner_config
            self.planner.configure(planner_config)
        if config is not None:
            self.config = config

    def reset(self) -> None:
        """A new episode: forget the waypoint, requests and stamps."""
        self.planner.reset()
        self.next_id = 1
        self.pending: Request | None = None
        self.pending_sent_at = 0.0
        self.active = False
        self.next_reason = REASON_REACHED
        self.last_stamp: float | None = None
        self.last_output: Output | None = None
        self._map: OccupancyMap | None = None
        self._pose: np.ndarray | None = None
        self._stale: dict[float, float] = {}  # stale stamp -> when it first came (since the last step)

    def _request(self, stamp: float, reason: int, occupancy: OccupancyMap, pose: np.ndarray, now: float) -> Output:
        mask = self.planner.navigable_mask(occupancy, tuple(pose))
        mask[STOP_INDEX] = True
        self.pending = Request(self.next_id, stamp, reason, mask, np.asarray(pose, dtype=np.float64))
        self.next_id += 1
        self.pending_sent_at = now
        self.active = False
        return Output(request=self.pending, stamp=stamp)

    def on_step(self, stamp: float, occupancy: OccupancyMap, pose: np.ndarray, now: float) -> Output:
        """A new observation (map + pose) at ``stamp``."""
        if self.last_stamp is not None and stamp < self.last_stamp:
            if not self._sent_again(stamp, now):
                return Output(note=f"stale stamp {stamp} < {self.last_stamp}: ignored")
            newer = self.last_stamp
            self.reset()
            warning = (
                f"step {stamp} came again {self.config.retry_after:g} s after a newer step ({newer}) was acted "
                "on: that one was not of this run; starting over from this step"
            )
            return replace(self.on_step(stamp, occupancy, pose, now), warning=warning)
        if self.last_stamp is not None and stamp == self.last_stamp and self.last_output is not None:
            if self.pending is not None:  # still waiting: the request may have been lost
                self.pending_sent_at = now
                return Output(request=self.pending, stamp=stamp, note="repeated stamp: request sent again")
            return self.last_output  # the action may have been lost: send it again
        self.last_stamp = stamp
        self._stale.clear()
        self._map, self._pose = occupancy, np.asarray(pose, dtype=np.float64)
        if not self.active:
            if self.pending is not None:  # a new step while waiting (should not happen in lockstep)
                out = self._request(stamp, REASON_RETRY, occupancy, pose, now)
            else:
                reason = REASON_EPISODE_START if self.next_id == 1 else self.next_reason
                self.next_reason = REASON_REACHED
                out = self._request(stamp, reason, occupancy, pose, now)
            self.last_output = out
            return out
        return self._act(stamp, now)

    MAX_STALE = 64  # stale stamps remembered between two steps (a flood of them must not grow memory)

    def _sent_again(self, stamp: float, now: float) -> bool:
        """Whether a stale ``stamp`` came first at least ``retry_after`` s ago (it is being re-sent)."""
        first = self._stale.setdefault(stamp, now)
        while len(self._stale) > self.MAX_STALE:
            del self._stale[next(iter(self._stale))]
        return now - first >= self.config.retry_after

    def _act(self, stamp: float, now: float) -> Output:
        step = self.planner.step(self._map, tuple(self._pose))
        path = np.asarray(step.path, dtype=np.float64) if step.path is not None else None
        if step.status == PlanStatus.ACTING or step.status == PlanStatus.STOP:
            out = Output(action=step.action, stamp=stamp, path=path)
            if step.status == PlanStatus.STOP:
                self.active = False
        elif step.status == PlanStatus.UNREACHABLE and step.action is not None:
            # A random navigable action now; a new decision at the next step.
            self.active = False
            self.next_reason = REASON_UNREACHABLE
            out = Output(action=step.action, stamp=stamp, path=path, note="waypoint unreachable: random action")
        else:  # reached or out of actions: ask again, now
            out = self._request(stamp, _REASON_OF.get(step.status, REASON_REACHED), self._map, self._pose, now)
        self.last_output = out
        return out

    def on_waypoint(self, request_id: int, index: int, now: float) -> Output:
        """The policy's answer. Anything but the pending request's id is ignored."""
        if self.pending is None or request_id != self.pending.request_id:
            return Output(
                note=f"waypoint for request {request_id} ignored (waiting for "
                f"{self.pending.request_id if self.pending else 'nothing'})"
            )
        if not 0 <= int(index) < 81:
            raise MessageError(f"waypoint index {index} is out of range 0..80")
        request = self.pending
        self.pending = None
        self.planner.set_waypoint(int(index), tuple(request.pose))
        self.active = True
        if self._map is None or self.last_stamp != request.stamp:
            return Output(note="waypoint set; acting at the next step")
        return self._act(request.stamp, now)

    def on_timer(self, now: float) -> Output:
        """Periodic check: resend a request nobody answered."""
        if self.pending is not None and now - self.pending_sent_at >= self.config.retry_after:
            self.pending_sent_at = now
            self.pending.reason = REASON_RETRY
            return Output(request=self.pending, stamp=self.pending.stamp, note="decision request timed out: retry")
        return Output()
