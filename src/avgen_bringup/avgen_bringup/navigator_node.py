"""navigator_node: serves the FindSound action, as Nav2's bt_navigator serves NavigateToPose.

  ros2 run avgen_bringup navigator_node
  ros2 action send_goal /avgen/find_sound avgen_msgs/action/FindSound \\
      "{split: test_unheard, index: 0}" --feedback

A goal names an episode as sim_node's ResetEpisode does (a benchmark episode, a seeded random one,
or a custom map and sound). The navigator starts it (/avgen/reset_episode), follows it on
/avgen/episode and /avgen/waypoint, sends feedback (steps, decisions, distance travelled, the
current waypoint) at most every ``feedback_period`` seconds, and returns the result (success, SPL,
soft SPL, SNA, distance to goal, actions, collisions, reason): SUCCEEDED when the agent stopped at
the sound, ABORTED when the episode failed (a wrong STOP, the step limit) or could not start. A
cancel stops the episode (/avgen/stop_episode) and returns CANCELED with where it stood; so does a
goal that runs longer than its ``timeout`` (or ``episode_timeout``), as ABORTED. A sim_node that
restarts mid-episode (its heartbeats' sequence starts again, or a new heartbeat writer of it
appears in the graph: a new process, whose episode is gone) aborts the goal at once with the
reason "sim_node restarted mid-episode: the episode was lost" instead of waiting for the timeout.
One goal at a time: a second one is rejected while one runs.

A lifecycle node: ``configure`` creates the service clients; ``activate`` starts the action
server and the subscriptions; ``deactivate`` aborts a running goal. The bookkeeping is
avgen_bringup.navigation (ROS-free, unit-tested).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future
from std_srvs.srv import Trigger

from avgen_bringup.navigation import EpisodeTracker, Outcome, RestartWatch, goal_problem
from avgen_msgs.action import FindSound
from avgen_msgs.msg import EpisodeStatus, Heartbeat, Waypoint
from avgen_msgs.srv import ResetEpisode
from avgen_ros import qos
from avgen_ros.lifecycle import HEARTBEAT_TOPIC, LifecycleNode, descriptor
from avgen_ros.node import run

SERVICE_TIMEOUT = 30.0  # s to wait for sim_node's answer to a reset or a stop
SIM_NODE = "/sim_node"
SIM_LOST = "sim_node restarted mid-episode: the episode was lost"
SEQUENCE_SLACK = 4  # heartbeats a late delivery may be behind the newest (1 s at 0.25 s)
GRAPH_PERIOD = 0.5  # s between two looks at sim_node's heartbeat writers in the graph


class NavigatorNode(LifecycleNode):
    def __init__(self, **kwargs) -> None:
        super().__init__("navigator_node", **kwargs)
        self.declare_parameter(
            "episode_timeout",
            300.0,
            descriptor("wall seconds a goal may run when it names no timeout of its own", low=1.0),
        )
        self.declare_parameter(
            "feedback_period", 0.2, descriptor("wall seconds between two feedback messages of a goal", low=0.0)
        )
        self.goal = None  # the running goal's handle
        self.tracker: EpisodeTracker | None = None
        self._waits: list[tuple[Callable[[], bool], float, Future]] = []
        self._stopping = ""
        self._lost = ""  # why the running goal's episode is gone ("" while it is not)
        self._sim = RestartWatch(SEQUENCE_SLACK)  # sim_node's heartbeats and writers
        self._graph_checked = float("-inf")

    # -- lifecycle --------------------------------------------------------------------------------
    def configure(self) -> None:
        self.episode_timeout = float(self.get_parameter("episode_timeout").value)
        self.feedback_period = float(self.get_parameter("feedback_period").value)
        if self.episode_timeout <= 0 or self.feedback_period < 0:
            raise ValueError("episode_timeout must be positive and feedback_period at least 0")
        self.goals = 0
        self.reset_client = self.create_client(ResetEpisode, "/avgen/reset_episode")
        self.stop_client = self.create_client(Trigger, "/avgen/stop_episode")
        self.last_feedback = float("-inf")

    def activate(self) -> None:
        self._stopping = ""
        self.subscribe(EpisodeStatus, "/avgen/episode", self.on_status, qos.COMMAND)
        self.subscribe(Waypoint, "/avgen/waypoint", self.on_waypoint, qos.COMMAND)
        self.subscribe(Heartbeat, HEARTBEAT_TOPIC, self.on_heartbeat, qos.HEARTBEAT)
        self.timer(0.05, self.on_timer)
        server = ActionServer(
            self,
            FindSound,
            "/avgen/find_sound",
            execute_callback=self.execute,
            goal_callback=self.on_goal,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
        )
        self.add_activation_entity(lambda s: s.destroy(), server)

    def deactivate(self) -> None:
        """A running goal is aborted and its episode stopped (the timer that checks the waits is
        gone from now on, so they are decided here)."""
        if self.goal is not None:
            self._stopping = "the navigator was deactivated"
            self._request_stop()
        for condition, _, future in self._waits:
            future.set_result(condition())
        self._waits.clear()

    def diagnostic_values(self) -> dict[str, object]:
        running = self.goal is not None and self.tracker is not None
        return {"goal": self.tracker.episode_id if running else "(none)", "goals": self.goals}

    def cleanup(self) -> None:
        self.destroy_client(self.reset_client)
        self.destroy_client(self.stop_client)

    # -- inputs -----------------------------------------------------------------------------------
    def on_status(self, msg: EpisodeStatus) -> None:
        if self.tracker is None or not self.tracker.status(msg) or self.goal is None:
            return
        now = time.monotonic()
        if now - self.last_feedback >= self.feedback_period or self.tracker.finished:
            self.last_feedback = now
            p = self.tracker.progress
            fb = FindSound.Feedback(steps=p.steps, decisions=p.decisions, distance_travelled=p.distance_travelled)
            fb.waypoint.x, fb.waypoint.y = p.waypoint
            self.goal.publish_feedback(fb)

    def on_waypoint(self, msg: Waypoint) -> None:
        if self.tracker is not None:
            self.tracker.waypoint(msg.request_id, msg.target.x, msg.target.y)

    def on_heartbeat(self, msg: Heartbeat) -> None:
        """sim_node's heartbeats counting from 0 again (beyond a reordering) while an episode of
        ours runs: a new process, so that episode no longer exists and no status of it will
        come. (Its first beats, unconfigured, are sent before discovery has matched us: they
        are lost, so the state alone would miss most restarts.)"""
        if msg.node == SIM_NODE and self._sim.beat(msg.sequence):
            self._sim_restarted()

    def _sim_restarted(self) -> None:
        running = self.goal is not None and self.tracker is not None and not self.tracker.finished
        if running and not self._lost:
            self._lost = SIM_LOST
            self.warn(f"FindSound: {self.tracker.episode_id}: {SIM_LOST}")

    def on_timer(self) -> None:
        now = time.monotonic()
        if now - self._graph_checked >= GRAPH_PERIOD:
            self._graph_checked = now
            writers = [
                info.endpoint_gid
                for info in self.get_publishers_info_by_topic(HEARTBEAT_TOPIC)
                if f"{info.node_namespace.rstrip('/')}/{info.node_name}" == SIM_NODE
            ]
            if self._sim.writers(writers):
                self._sim_restarted()
        for wait in list(self._waits):
            condition, deadline, future = wait
            if condition() or now > deadline:
                self._waits.remove(wait)
                future.set_result(condition())

    def _until(self, condition: Callable[[], bool], timeout: float) -> Future:
        """A future that is True once ``condition()`` holds, False after ``timeout`` s (checked by
        the activation's timer; when inactive, at once)."""
        future = Future()
        if self.is_active or not self._stopping:
            self._waits.append((condition, time.monotonic() + timeout, future))
        else:
            future.set_result(condition())
        return future

    # -- the action -------------------------------------------------------------------------------
    def on_goal(self, request) -> GoalResponse:
        if self.goal is not None:
            self.warn("FindSound goal rejected: one is running (cancel it first)")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _request_stop(self) -> Future:
        return self.stop_client.call_async(Trigger.Request())

    async def execute(self, goal_handle) -> FindSound.Result:
        self.goal = goal_handle
        self.tracker = None
        self._lost = ""
        self.goals += 1
        self.last_feedback = float("-inf")
        g = goal_handle.request
        try:
            problem = goal_problem(g.timeout)
            if problem is not None:
                return self._finish(goal_handle, None, f"goal refused: {problem}")
            # Waited for, not just checked: a navigator restarted a moment ago may not have
            # discovered sim_node's service yet (every goal then failed at once).
            if not await self._until(self.reset_client.service_is_ready, SERVICE_TIMEOUT):
                return self._finish(
                    goal_handle,
                    None,
                    f"reset failed: no /avgen/reset_episode within {SERVICE_TIMEOUT:.0f} s (is sim_node active?)",
                )
            reset = self.reset_client.call_async(
                ResetEpisode.Request(
                    mode=g.mode, split=g.split, index=g.index, seed=g.seed, map_yaml=g.map_yaml, sound=g.sound
                )
            )
            if not await self._until(reset.done, SERVICE_TIMEOUT):
                return self._finish(goal_handle, None, f"reset failed: no answer within {SERVICE_TIMEOUT:.0f} s")
            answer = reset.result()
            if not answer.success:
                return self._finish(goal_handle, None, f"reset failed: {answer.message}")
            self.tracker = tracker = EpisodeTracker(answer.episode_id)
            self.get_logger().info(f"FindSound: {answer.episode_id} started")
            timeout = g.timeout if g.timeout > 0 else self.episode_timeout
            await self._until(
                lambda: tracker.finished or goal_handle.is_cancel_requested or bool(self._stopping or self._lost),
                timeout,
            )
            if tracker.finished:
                return self._finish(goal_handle, tracker.outcome())
            if self._lost:  # nothing left to stop
                return self._finish(goal_handle, tracker.outcome(self._lost))
            if goal_handle.is_cancel_requested:
                why = "canceled"
            elif self._stopping:
                why = self._stopping
            else:
                why = f"timeout after {timeout:.0f} s"
            stop = self._request_stop()
            await self._until(stop.done, SERVICE_TIMEOUT)
            return self._finish(goal_handle, tracker.outcome(why), canceled=goal_handle.is_cancel_requested)
        finally:
            self.goal = None

    def _finish(self, goal_handle, outcome: Outcome | None, why: str = "", canceled: bool = False):
        if outcome is None:
            outcome = Outcome(False, 0.0, 0.0, 0.0, float("nan"), 0, 0, "", why)
        result = FindSound.Result(
            success=outcome.success,
            spl=outcome.spl,
            soft_spl=outcome.soft_spl,
            sna=outcome.sna,
            distance_to_goal=outcome.distance_to_goal,
            actions=outcome.actions,
            collisions=outcome.collisions,
            episode_id=outcome.episode_id,
            reason=outcome.reason,
        )
        if canceled:
            goal_handle.canceled()
        elif outcome.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        if outcome.episode_id:
            self.get_logger().info(f"FindSound: {outcome.episode_id} ended: {outcome.reason}")
        else:  # refused before an episode started: a flood of bad goals is one line per cause
            self.warn(f"FindSound: no episode started: {outcome.reason}")
        return result


def main(argv: list[str] | None = None) -> int:
    return run(NavigatorNode, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main())
