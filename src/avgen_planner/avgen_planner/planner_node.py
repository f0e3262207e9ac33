"""planner_node: turns the policy's waypoints into low-level actions on the occupancy map.

  ros2 run avgen_planner planner_node --ros-args \\
      --params-file $(ros2 pkg prefix --share avgen_bringup)/config/planner_node.yaml

Subscribes /avgen/occupancy (nav_msgs/OccupancyGrid), /odom, /avgen/waypoint
(avgen_msgs/Waypoint), /avgen/episode. Publishes /avgen/action (avgen_msgs/DiscreteAction,
stamped with the observation it answers), /avgen/plan (nav_msgs/Path in odom), /avgen/waypoint_marker
(visualization_msgs/MarkerArray: the current waypoint, for RViz / Foxglove) and
/avgen/decision_request (avgen_msgs/DecisionRequest, with the 9 x 9 navigability mask) when it
needs a new waypoint; an unanswered request is repeated after ``decision.retry_after`` seconds
(wall clock). Out-of-range or stale waypoints are dropped with a warning.

A lifecycle node: ``configure`` reads the parameters (``--help`` lists them: ``planner.*``
PlannerConfig, ``decision.*`` DecisionConfig, ``sync.*``, ``frame_id``); ``activate`` subscribes
and starts the retry timer. ``planner.*`` and ``decision.*`` can be changed while it runs
(``ros2 param set``; checked as when configured, used from the next step); ``sync.*`` and
``frame_id`` are read when it is configured.
"""

from __future__ import annotations

import sys
import time

from nav_msgs.msg import OccupancyGrid, Odometry, Path
from visualization_msgs.msg import Marker, MarkerArray

from avgen_msgs.msg import DecisionRequest, DiscreteAction, EpisodeStatus, Waypoint
from avgen_perception.occupancy import OccupancyMap
from avgen_perception.sync import StepSync
from avgen_planner.decision import DecisionConfig, DecisionLoop, Output
from avgen_planner.planner import PlannerConfig
from avgen_ros import convert, qos
from avgen_ros.lifecycle import LifecycleNode
from avgen_ros.node import run
from avgen_ros.params import (
    declare_config,
    declare_frame_and_sync,
    read_config,
    read_frame_and_sync,
    startup_only,
    watch_config,
)
from avgen_sim import kernels


class PlannerNode(LifecycleNode):
    def __init__(self, **kwargs) -> None:
        super().__init__("planner_node", **kwargs)
        declare_config(self, PlannerConfig, "planner", read=False)
        declare_config(self, DecisionConfig, "decision", read=False)
        declare_frame_and_sync(self)
        self.loop: DecisionLoop | None = None
        watch_config(self, "planner", lambda: self._current(PlannerConfig, "planner"), self.on_planner_config)
        watch_config(self, "decision", lambda: self._current(DecisionConfig, "decision"), self.on_decision_config)
        startup_only(self, ["frame_id", "sync.*"])

    def _current(self, cls, prefix: str):
        if self.loop is None:
            return read_config(self, cls, prefix)
        return self.loop.planner_config if prefix == "planner" else self.loop.config

    def configure(self) -> None:
        self.loop = DecisionLoop(
            read_config(self, PlannerConfig, "planner"), read_config(self, DecisionConfig, "decision")
        )
        kernels.warm_up()  # compiled (or loaded from the cache) now, not in the first callback
        self.frame_id, tolerance, max_jump = read_frame_and_sync(self)
        self.sync = StepSync(tolerance=tolerance, max_jump=max_jump)
        self.action_pub = self.publisher(DiscreteAction, "/avgen/action", qos.COMMAND)
        self.path_pub = self.publisher(Path, "/avgen/plan", qos.COMMAND)
        self.marker_pub = self.publisher(MarkerArray, "/avgen/waypoint_marker", qos.COMMAND)
        self.request_pub = self.publisher(DecisionRequest, "/avgen/decision_request", qos.COMMAND)

    def activate(self) -> None:
        self.subscribe(OccupancyGrid, "/avgen/occupancy", self.on_map, qos.MAP)
        self.subscribe(Odometry, "/odom", self.on_odom, qos.SENSOR)
        self.subscribe(Waypoint, "/avgen/waypoint", self.on_waypoint, qos.COMMAND)
        self.subscribe(EpisodeStatus, "/avgen/episode", self.on_episode, qos.COMMAND)
        self.timer(0.1, self.on_timer)

    def cleanup(self) -> None:
        self.loop = None

    def on_planner_config(self, config: PlannerConfig) -> None:
        if self.loop is None:  # not configured: configure reads the parameters
            return
        self.loop.configure(planner_config=config)
        self.get_logger().info(f"planner parameters changed: {config}")

    def on_decision_config(self, config: DecisionConfig) -> None:
        if self.loop is None:
            return
        self.loop.configure(config=config)
        self.get_logger().info(f"decision parameters changed: {config}")

    def on_episode(self, msg: EpisodeStatus) -> None:
        reset, ready = self.sync.episode(
            msg.episode_id, convert.seconds(msg.header.stamp), msg.step, self.loop.last_stamp
        )
        if reset:
            self.loop.reset()
        self.act(ready)

    def on_odom(self, msg: Odometry) -> None:
        stamped = convert.stamped_pose(msg, self.warn)
        if stamped is None:
            return
        jumped, ready = self.sync.odom(*stamped)
        if jumped:
            self.warn("odometry jumped: forgetting the current waypoint")
            self.loop.reset()
        self.act(ready)

    def on_map(self, msg: OccupancyGrid) -> None:
        try:
            occupancy = OccupancyMap.from_grid_values(
                convert.msg_to_occupancy(msg),
                msg.info.resolution,
                (msg.info.origin.position.x, msg.info.origin.position.y),
            )
        except ValueError as exc:
            self.warn(f"occupancy grid dropped: {exc}")
            return
        self.act(self.sync.grid(convert.seconds(msg.header.stamp), occupancy))

    def act(self, steps: list) -> None:
        for t, occupancy, pose in steps:
            out = self.loop.on_step(t, occupancy, pose, time.monotonic())
            if out.warning:
                self.warn(out.warning)
            self.publish(out)

    def on_waypoint(self, msg: Waypoint) -> None:
        try:
            out = self.loop.on_waypoint(msg.request_id, msg.index, time.monotonic())
        except ValueError as exc:
            self.warn(f"waypoint dropped: {exc}")
            return
        if out.note and out.action is None and out.request is None:
            self.get_logger().debug(out.note)
        self.publish(out)

    def on_timer(self) -> None:
        out = self.loop.on_timer(time.monotonic())
        if out.request is not None:
            self.warn(out.note)
        self.publish(out)

    def publish(self, out: Output) -> None:
        if out.stamp is None:
            return
        t = convert.stamp(out.stamp)
        if out.request is not None:
            req = DecisionRequest(request_id=out.request.request_id, reason=out.request.reason)
            req.header.stamp, req.header.frame_id = t, self.frame_id
            req.navigable = [bool(v) for v in out.request.navigable]
            self.request_pub.publish(req)
        if out.action is not None:
            act = DiscreteAction(action=int(out.action))
            act.header.stamp, act.header.frame_id = t, "base_link"
            self.action_pub.publish(act)
        if out.path is not None:
            self.path_pub.publish(convert.path_msg(out.path, t, self.frame_id))
            if len(out.path):
                target = out.path[-1]
                self.marker_pub.publish(
                    MarkerArray(
                        markers=[
                            convert.marker(
                                "waypoint",
                                0,
                                Marker.CYLINDER,
                                target,
                                0.0,
                                (0.3, 0.3, 0.1),
                                (0.17, 0.63, 0.17),
                                t,
                                self.frame_id,
                                z=0.05,
                            )
                        ]
                    )
                )


def main(argv: list[str] | None = None) -> int:
    return run(PlannerNode, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main())
