"""The planner node's decision loop, without ROS."""

from __future__ import annotations

import numpy as np
import pytest

from avgen_perception.occupancy import OccupancyMap
from avgen_planner.decision import (
    REASON_EPISODE_START,
    REASON_MAX_ACTIONS,
    REASON_RETRY,
    DecisionConfig,
    DecisionLoop,
)
from avgen_planner.planner import STOP, STOP_INDEX, PlannerConfig, waypoint_index

POSE = np.zeros(3)


def loop(**kw) -> DecisionLoop:
    return DecisionLoop(PlannerConfig(), DecisionConfig(**kw))


def test_episode_start_asks_for_a_waypoint_then_acts_on_the_answer():
    d = loop()
    out = d.on_step(0.0, OccupancyMap(), POSE, now=0.0)
    assert out.action is None and out.request.request_id == 1 and out.request.reason == REASON_EPISODE_START
    assert out.request.navigable.shape == (81,) and out.request.navigable[STOP_INDEX]
    assert d.on_waypoint(7, waypoint_index(3, 0), now=0.1).action is None  # not the pending id: ignored
    out = d.on_waypoint(1, waypoint_index(3, 0), now=0.1)
    assert out.action == 1 and out.stamp == 0.0  # straight ahead on an empty map: move forward
    assert out.path is not None and len(out.path) == 4


def test_repeated_stamp_resends_older_stamp_is_ignored():
    d = loop()
    d.on_step(0.0, OccupancyMap(), POSE, now=0.0)
    first = d.on_waypoint(1, waypoint_index(2, 1), now=0.0)
    again = d.on_step(0.0, OccupancyMap(), POSE, now=0.5)
    assert again.action == first.action and again.stamp == 0.0
    moved = d.on_step(1.0, OccupancyMap(), np.array([1.0, 0.0, 0.0]), now=1.0)
    assert moved.action is not None
    assert d.on_step(0.0, OccupancyMap(), POSE, now=1.1).action is None


def test_a_stale_step_sent_again_after_retry_after_starts_over():
    """A step stamped a few seconds ahead (mis-stamped, forged) was acted on: the real step, which
    the sim re-sends while it waits for its action, used to be ignored as stale until sim time
    caught up - in lockstep, never (found by fuzzing planner_node)."""
    d = loop(retry_after=1.0)
    d.on_step(0.0, OccupancyMap(), POSE, now=0.0)
    d.on_waypoint(1, waypoint_index(2, 0), now=0.0)
    assert d.on_step(4.3, OccupancyMap(), POSE, now=0.1).action is not None  # ahead: acted on
    assert d.on_step(1.0, OccupancyMap(), POSE, now=0.2).stamp is None  # stale: ignored
    assert d.on_step(1.0, OccupancyMap(), POSE, now=0.9).stamp is None  # a late copy: still ignored
    out = d.on_step(1.0, OccupancyMap(), POSE, now=1.2)  # sent again after retry_after
    assert out.stamp == 1.0 and out.request.reason == REASON_EPISODE_START and "starting over" in out.warning
    assert d.on_waypoint(out.request.request_id, waypoint_index(2, 0), now=1.2).action is not None
    assert not d.on_step(2.0, OccupancyMap(), np.array([1.0, 0.0, 0.0]), now=1.3).warning


def test_stale_stamps_remembered_are_bounded():
    d = loop(retry_after=1.0)
    d.on_step(1e6, OccupancyMap(), POSE, now=0.0)
    for i in range(1000):
        d.on_step(float(i), OccupancyMap(), POSE, now=0.0)
    assert len(d._stale) == DecisionLoop.MAX_STALE


def test_centre_waypoint_is_stop():
    d = loop()
    d.on_step(0.0, OccupancyMap(), POSE, now=0.0)
    assert d.on_waypoint(1, STOP_INDEX, now=0.0).action == STOP


def wall_map() -> OccupancyMap:
    """A wall across the way, 1.5 m ahead, from 3.5 m left to 3.5 m right of the start."""
    m = OccupancyMap()
    rows, cols = m.world_to_cell(np.array([1.5, 1.5]), np.array([-3.5, 3.5]))
    m.occupied[rows[0] : rows[1] + 1, cols[0]] = 1.0
    m.explored[rows[0] : rows[1] + 1, cols[0]] = 1.0
    return m


def test_budget_of_ten_actions_then_a_new_request():
    d = loop()
    occupancy = wall_map()
    d.on_step(0.0, occupancy, POSE, now=0.0)
    out = d.on_waypoint(1, waypoint_index(3, 0), now=0.0)  # behind the wall: a detour of more than 10
    actions = [out.action]
    pose = POSE.copy()
    for k in range(1, 20):
        if out.action == 1:
            pose = pose + np.array([np.cos(pose[2]), np.sin(pose[2]), 0.0])
        elif out.action == 2:
            pose = pose + np.array([0, 0, np.pi / 2])
        elif out.action == 3:
            pose = pose - np.array([0, 0, np.pi / 2])
        out = d.on_step(float(k), occupancy, pose, now=float(k))
        if out.request is not None:
            break
        actions.append(out.action)
    assert len(actions) == 10
    assert out.request.reason == REASON_MAX_ACTIONS and out.request.request_id == 2


def test_unanswered_request_is_sent_again():
    d = loop(retry_after=0.5)
    out = d.on_step(0.0, OccupancyMap(), POSE, now=10.0)
    assert d.on_timer(10.2).request is None
    retry = d.on_timer(10.6)
    assert retry.request.request_id == out.request.request_id and retry.request.reason == REASON_RETRY
    assert d.on_timer(10.7).request is None


def test_out_of_range_waypoint_index_is_refused():
    d = loop()
    d.on_step(0.0, OccupancyMap(), POSE, now=0.0)
    with pytest.raises(ValueError, match="out of range"):
        d.on_waypoint(1, 99, now=0.0)
