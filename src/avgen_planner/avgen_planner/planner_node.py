"""planner_node: turns the policy's waypoints into low-level actions on the occupancy map.

  ros2 run avgen_planner planner_node --ros-args \\
      --params-file $(ros2 pkg prefix --share avgen_bringup)/config/planner_node.yaml

Subscribes /avgen/occupancy (nav_msgs/OccupancyGrid), /odom, /avgen/waypoint
(avgen_msgs/Waypoint), /avgen/episode. Publishes /avgen/action (avgen_msgs/DiscreteAction,
stamped with the observation it answers), /avgen/plan (nav_msgs/Path in odom), /avgen/waypoint_marker
(visualization_msgs/MarkerArray: the current waypoint, for RViz / Foxglove) and
/avgen/decision_request (avgen_msgs/DecisionRequest, with the 9 x 9 navigability mask) when it
needs a new waypoint; an unanswered request is repeated after ``decision.retry_after`` seconds
(wall clock). Out-of-range or stale waypoints are dropped with a warning. Parameters:
``planner.*`` (PlannerConfig), ``decision.*`` (DecisionConfig), ``sync.*``, ``frame_id``.
``planner.*`` and ``decision.*`` can be changed while it runs (``ros2 param set``; checked as at
start-up, used from the next step); ``sync.*`` and ``frame_id`` are read at start-up only.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from visualization_msgs.msg import Marker, MarkerArray

from avgen_msgs.msg import DecisionRequest, DiscreteAction, EpisodeStatus, Waypoint
from avgen_perception.occupancy import OccupancyMap
from avgen_perception.sync import EpisodeGate, Pairing, PoseBuffer
from avgen_planner.decision import DecisionConfig, DecisionLoop, Output
from avgen_planner.planner import PlannerConfig
from avgen_ros import convert, qos
from avgen_ros.node import RateLimitedWarnings, cli_help, run
from avgen_ros.params import declare_config, startup_only, watch_config


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__("planner_node")
        self.warn = RateLimitedWarnings(self)
        self.loop = DecisionLoop(
            declare_config(self, PlannerConfig, "planner"), declare_config(self, DecisionConfig, "decision")
        )
        self.frame_id = self.declare_parameter("frame_id", "odom").value
        self.poses = PoseBuffer(
            tolerance=self.declare_parameter("sync.tolerance", 0.02).value,
            max_jump=self.declare_parameter("sync.max_jump", 2.0).value,
        )
        watch_config(self, "planner", lambda: self.loop.planner_config, self.on_planner_config)
        watch_config(self, "decision", lambda: self.loop.config, self.on_decision_config)
        startup_only(self, ["frame_id", "sync.*"])
        self.pairing = Pairing(self.poses)
        self.gate = EpisodeGate()
        self.deferred: tuple[float, OccupancyMap, np.ndarray] | None = None
        self.action_pub = self.create_publisher(DiscreteAction, "/avgen/action", qos.COMMAND)
        self.path_pub = self.create_publisher(Path, "/avgen/plan", qos.COMMAND)
        self.marker_pub = self.create_publisher(MarkerArray, "/avgen/waypoint_marker", qos.COMMAND)
        self.request_pub = self.create_publisher(DecisionRequest, "/avgen/decision_request", qos.COMMAND)
        self.create_subscription(OccupancyGrid, "/avgen/occupancy", self.on_map, qos.MAP)
        self.create_subscription(Odometry, "/odom", self.on_odom, qos.SENSOR)
        self.create_subscription(Waypoint, "/avgen/waypoint", self.on_waypoint, qos.COMMAND)
        self.create_subscription(EpisodeStatus, "/avgen/episode", self.on_episode, qos.COMMAND)
        self.create_timer(0.1, self.on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_planner_config(self, config: PlannerConfig) -> None:
        self.loop.configure(planner_config=config)
        self.get_logger().info(f"planner parameters changed: {config}")

    def on_decision_config(self, config: DecisionConfig) -> None:
        self.loop.configure(config=config)
        self.get_logger().info(f"decision parameters changed: {config}")

    def on_episode(self, msg: EpisodeStatus) -> None:
        """Messages on different topics arrive in no guaranteed order: a step is acted on only
        once the status of its stamp is in (see :meth:`step`), and a new episode forgets only what
        is stamped before its start."""
        t = convert.seconds(msg.header.stamp)
        start = self.gate.status(msg.episode_id, t, msg.step)
        if start is not None:
            gone = self.gate.before_start
            if self.loop.last_stamp is None or gone(self.loop.last_stamp):
                self.loop.reset()
            self.poses.drop_before(start - self.poses.tolerance)
            self.pairing.drop_before(start - EpisodeGate.EPS)
            if self.deferred is not None and gone(self.deferred[0]):
                self.deferred = None
        if self.deferred is not None and self.gate.known(self.deferred[0]):
            ready, self.deferred = self.deferred, None
            self.step(*ready)

    def on_odom(self, msg: Odometry) -> None:
        stamped = convert.stamped_pose(msg, self.warn)
        if stamped is None:
            return
        if self.poses.push(*stamped):
            self.warn("odometry jumped: forgetting the current waypoint")
            self.loop.reset()
        for t, grid, p in self.pairing.pose_arrived():
            self.step(t, grid, p)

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
        for t, grid, p in self.pairing.add(convert.seconds(msg.header.stamp), occupancy):
            self.step(t, grid, p)

    def step(self, t: float, occupancy: OccupancyMap, pose: np.ndarray) -> None:
        if not self.gate.known(t):
            self.deferred = (t, occupancy, pose)  # the episode of t is not known yet: wait for it
            return
        self.publish(self.loop.on_step(t, occupancy, pose, time.monotonic()))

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
    if cli_help(argv, __doc__):
        return 0
    return run(PlannerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
