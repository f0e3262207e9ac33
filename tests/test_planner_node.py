"""planner_node over DDS: decision requests, waypoints in, the core's actions out; retries; bad
waypoints dropped without a crash."""

from __future__ import annotations

import numpy as np
import pytest
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph import NodeProcess, Probe

from avgen_msgs.msg import DecisionRequest, DiscreteAction, Waypoint
from avgen_perception.occupancy import OccupancyMap
from avgen_planner.decision import REASON_EPISODE_START, REASON_RETRY, DecisionLoop
from avgen_planner.planner import waypoint_index
from avgen_ros import convert, qos
from avgen_sim.episodes import load_split, resolve
from avgen_sim.navgraph import HEADING_YAW
from avgen_sim.world import SceneLibrary

pytestmark = pytest.mark.dds


def test_planner_node_requests_acts_and_retries(tmp_path):
    library = SceneLibrary()
    res = resolve(load_split("val_unheard")[20], library)
    g = res.entry.graph
    x, y = g.positions[res.start_node]
    depth = res.entry.depth.render(x, y, HEADING_YAW[res.episode.start_heading])
    occupancy = OccupancyMap()
    pose = np.zeros(3)  # the start pose is the odom origin
    occupancy.update(depth, pose)
    grid = convert.occupancy_to_msg(
        occupancy.to_grid_values(), occupancy.resolution, occupancy.origin, convert.stamp(0.0)
    )
    planner = NodeProcess(
        "avgen_planner",
        "planner_node",
        "-p",
        "use_sim_time:=false",
        "-p",
        "decision.retry_after:=0.5",
        log_dir=tmp_path,
    )
    probe = Probe("driver")
    n = probe.node
    got_requests: list[DecisionRequest] = []
    got_actions: list[DiscreteAction] = []
    got_paths: list[Path] = []
    n.create_subscription(DecisionRequest, "/avgen/decision_request", got_requests.append, qos.COMMAND)
    n.create_subscription(DiscreteAction, "/avgen/action", got_actions.append, qos.COMMAND)
    n.create_subscription(Path, "/avgen/plan", got_paths.append, qos.COMMAND)
    map_pub = n.create_publisher(OccupancyGrid, "/avgen/occupancy", qos.MAP)
    odom_pub = n.create_publisher(Odometry, "/odom", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    wp_pub = n.create_publisher(Waypoint, "/avgen/waypoint", qos.COMMAND)
    try:
        probe.wait_for_subscribers(map_pub)
        probe.wait_for_subscribers(odom_pub)
        probe.wait_for_subscribers(wp_pub)
        probe.wait_for_publishers("/avgen/action")
        map_pub.publish(grid)  # transient local: delivered even if the node subscribes late
        for _attempt in range(20):
            odom_pub.publish(convert.pose_to_odom(pose, convert.stamp(0.0)))
            if probe.spin_until(lambda: len(got_requests) > 0, 0.3):
                break
        first = got_requests[0]
        assert first.request_id == 1 and first.reason == REASON_EPISODE_START
        assert convert.seconds(first.header.stamp) == 0.0 and first.navigable[40]
        # Nobody answers: the request comes again, same id, reason RETRY.
        assert probe.spin_until(lambda: any(r.reason == REASON_RETRY for r in got_requests), 5.0)
        assert {r.request_id for r in got_requests} == {1}
        # A waypoint that is out of range, and one for another request: both dropped.
        wp_pub.publish(Waypoint(request_id=1, index=99))
        wp_pub.publish(Waypoint(request_id=5, index=waypoint_index(2, 0)))
        assert not probe.spin_until(lambda: len(got_actions) > 0, 1.0)
        # The real answer: the action the core computes on the same map, pose and waypoint.
        navigable = np.array(first.navigable)
        target = next(
            i
            for i in (waypoint_index(2, 0), waypoint_index(1, 1), waypoint_index(0, 2), waypoint_index(-1, 0))
            if navigable[i]
        )
        wp_pub.publish(Waypoint(request_id=1, index=target))
        assert probe.spin_until(lambda: len(got_actions) > 0, 5.0)
        core = DecisionLoop()
        core.on_step(0.0, OccupancyMap.from_grid_values(occupancy.to_grid_values(), 0.1, occupancy.origin), pose, 0.0)
        expected = core.on_waypoint(1, target, 0.0)
        assert got_actions[0].action == expected.action
        assert convert.seconds(got_actions[0].header.stamp) == 0.0
        assert probe.spin_until(lambda: len(got_paths) > 0, 2.0)
        assert got_paths[0].header.frame_id == "odom" and len(got_paths[0].poses) >= 2
        assert planner.alive()
    finally:
        probe.close()
        planner.stop()
    log = planner.log()
    assert "waypoint dropped: waypoint index 99 is out of range 0..80" in log
    assert "decision request timed out: retry" in log
    assert "Traceback" not in log
