"""Driving episodes through a running node graph: reset, wait for the end, collect the result.

An rclpy client of sim_node's ResetEpisode service and EpisodeStatus topic; the supervisor is
polled while waiting, so a node that dies is restarted during the episode.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import rclpy
from action_msgs.msg import GoalStatus
from nav_msgs.msg import Path
from rclpy.action import ActionClient
from rclpy.node import Node

from avgen_msgs.action import FindSound
from avgen_msgs.msg import EpisodeStatus
from avgen_msgs.srv import ResetEpisode
from avgen_ros import qos
from avgen_ros.executor import make_executor
from avgen_ros.spin import spin_until

RUNNING, SUCCEEDED, FAILED = 0, 1, 2


@dataclass
class EpisodeResult:
    episode_id: str
    success: float
    spl: float
    sna: float
    soft_spl: float
    distance_to_goal: float
    num_actions: int
    collisions: int
    reason: str
    wall_s: float
    trajectory_odom: list = field(default_factory=list)
    actions: str = ""  # the applied low-level actions as digits, as the evaluator's rows

    def row(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "trajectory_odom"}


class EpisodeClient:
    def __init__(self, name: str = "avgen_stack") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = make_executor(context=self.context)
        self.executor.add_node(self.node)
        self.reset_client = self.node.create_client(ResetEpisode, "/avgen/reset_episode")
        self.find_sound_client = ActionClient(self.node, FindSound, "/avgen/find_sound")
        self.status: EpisodeStatus | None = None
        self.path: Path | None = None
        self.node.create_subscription(EpisodeStatus, "/avgen/episode", self._on_status, qos.COMMAND)
        self.node.create_subscription(Path, "/avgen/trajectory", self._on_path, qos.COMMAND)

    def _on_status(self, msg: EpisodeStatus) -> None:
        self.status = msg

    def _on_path(self, msg: Path) -> None:
        self.path = msg

    def spin_until(self, condition: Callable[[], bool], timeout: float, tick: Callable[[], None] | None = None) -> bool:
        return spin_until(self.executor, condition, timeout, tick)

    def run_episode(self, split: str, index: int, timeout: float, tick=None) -> EpisodeResult:
        request = ResetEpisode.Request(mode=ResetEpisode.Request.MODE_BENCHMARK, split=split, index=index)
        start = time.monotonic()
        future = self.reset_client.call_async(request)
        if not self.spin_until(future.done, 30.0, tick) or not future.result().success:
            why = future.result().message if future.done() else "no answer from /avgen/reset_episode"
            return EpisodeResult(
                f"{split}/{index:04d}",
                0.0,
                0.0,
                0.0,
                0.0,
                float("nan"),
                0,
                0,
                f"reset failed: {why}",
                time.monotonic() - start,
            )
        episode_id = future.result().episode_id

        def finished() -> bool:
            s = self.status
            return s is not None and s.episode_id == episode_id and s.state != RUNNING

        done = self.spin_until(finished, timeout, tick)
        s = self.status
        wall = time.monotonic() - start
        path = [(p.pose.position.x, p.pose.position.y) for p in self.path.poses] if self.path is not None else []
        if not done:
            return EpisodeResult(
                episode_id,
                0.0,
                0.0,
                0.0,
                0.0,
                float(s.distance_to_goal) if s else float("nan"),
                int(s.step) if s else 0,
                int(s.collisions) if s else 0,
                f"timeout after {timeout:.0f} s",
                wall,
                path,
            )
        return EpisodeResult(
            episode_id,
            float(s.success),
            float(s.spl),
            float(s.sna),
            float(s.soft_spl),
            float(s.distance_to_goal),
            int(s.step),
            int(s.collisions),
            s.reason,
            wall,
            path,
            "".join(str(int(a)) for a in s.actions),
        )

    def find_sound(
        self, split: str, index: int, timeout: float, tick=None, lost: Callable[[], str] | None = None
    ) -> EpisodeResult:
        """One benchmark episode as a FindSound goal of the navigator (the way a user commands the
        stack); the action sequence comes from the episode's last status. ``lost()`` says why the
        goal can no longer end ("" while it can): a navigator that died took the goal with it, and
        its result would never come."""
        start = time.monotonic()

        def failed(why: str) -> EpisodeResult:
            return EpisodeResult(
                f"{split}/{index:04d}", 0.0, 0.0, 0.0, 0.0, float("nan"), 0, 0, why, time.monotonic() - start
            )

        if not self.spin_until(lambda: self.find_sound_client.server_is_ready(), 30.0, tick):
            return failed("no /avgen/find_sound action server (is navigator_node active?)")
        goal = FindSound.Goal(mode=FindSound.Goal.MODE_BENCHMARK, split=split, index=index, timeout=timeout)
        sent = self.find_sound_client.send_goal_async(goal)
        if not self.spin_until(sent.done, 30.0, tick) or not sent.result().accepted:
            return failed("the FindSound goal was not accepted")
        result = sent.result().get_result_async()
        why_lost = ""

        def ended() -> bool:
            nonlocal why_lost
            why_lost = lost() if lost is not None else ""
            return result.done() or bool(why_lost)

        if not self.spin_until(ended, timeout + 30.0, tick):
            sent.result().cancel_goal_async()
            return failed(f"no FindSound result within {timeout + 30.0:.0f} s")
        if not result.done():
            return failed(why_lost)
        r = result.result().result
        if result.result().status not in (
            GoalStatus.STATUS_SUCCEEDED,
            GoalStatus.STATUS_ABORTED,
            GoalStatus.STATUS_CANCELED,
        ):
            return failed(f"FindSound ended with status {result.result().status}")
        s = self.status if self.status is not None and self.status.episode_id == r.episode_id else None
        path = [(p.pose.position.x, p.pose.position.y) for p in self.path.poses] if self.path is not None else []
        return EpisodeResult(
            r.episode_id or f"{split}/{index:04d}",
            float(r.success),
            float(r.spl),
            float(r.sna),
            float(r.soft_spl),
            float(r.distance_to_goal),
            int(r.actions),
            int(r.collisions),
            r.reason,
            time.monotonic() - start,
            path,
            "".join(str(int(a)) for a in s.actions) if s is not None else "",
        )

    def close(self) -> None:
        self.find_sound_client.destroy()
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def odom_to_map(points: list, start: tuple[float, float], heading_yaw: float) -> np.ndarray:
    """Trajectory points from the episode's odom frame back to the scene's map frame."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c, s = np.cos(heading_yaw), np.sin(heading_yaw)
    return np.column_stack([start[0] + c * p[:, 0] - s * p[:, 1], start[1] + s * p[:, 0] + c * p[:, 1]])
