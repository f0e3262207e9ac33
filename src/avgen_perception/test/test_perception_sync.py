"""Pairing observations with odometry by stamp."""

from __future__ import annotations

import numpy as np

from avgen_perception.sync import MapFeed, Pairing, PoseBuffer


def test_exact_and_nearest_within_tolerance():
    poses = PoseBuffer(tolerance=0.02)
    poses.push(1.0, np.array([1.0, 0, 0]))
    poses.push(1.05, np.array([2.0, 0, 0]))
    assert poses.lookup(1.0)[0] == 1.0
    assert poses.lookup(1.04)[0] == 2.0
    assert poses.lookup(1.025) is None


def test_observation_waits_for_its_pose_then_pairs():
    poses = PoseBuffer()
    pairing = Pairing(poses)
    assert pairing.add(3.0, "depth-3") == []
    poses.push(2.0, np.zeros(3))
    assert pairing.pose_arrived() == []
    poses.push(3.0, np.ones(3))
    ready = pairing.pose_arrived()
    assert [(t, obs) for t, obs, _ in ready] == [(3.0, "depth-3")]
    assert pairing.pending == {}


def test_observation_older_than_all_matching_odometry_is_dropped():
    poses = PoseBuffer()
    pairing = Pairing(poses)
    poses.push(1.0, np.zeros(3))
    poses.push(2.0, np.zeros(3))
    assert pairing.add(1.5, "never") == []  # odometry has passed 1.5 without a pose for it
    assert pairing.dropped == 1 and pairing.pending == {}


def test_pending_is_bounded():
    pairing = Pairing(PoseBuffer(), max_pending=3)
    for t in range(6):
        pairing.add(float(t), t)
    assert sorted(pairing.pending) == [3.0, 4.0, 5.0] and pairing.dropped == 3


def test_jumps_and_time_going_back_are_reported():
    poses = PoseBuffer(max_jump=2.0)
    assert not poses.push(0.0, np.array([0.0, 0.0, 0.0]))
    assert not poses.push(1.0, np.array([1.0, 0.0, 0.0]))
    assert poses.push(2.0, np.array([5.0, 0.0, 0.0]))  # 4 m in one step
    assert len(poses.stamps) == 1
    assert poses.push(0.5, np.array([5.0, 0.0, 0.0]))  # time went backwards (a bag looped)


def test_a_late_pose_within_the_history_is_filed_in_order_not_a_time_reset():
    poses = PoseBuffer(max_jump=2.0)
    for t in (0.0, 1.0, 3.0):
        assert not poses.push(t, np.array([t * 0.25, 0.0, 0.0]))
    assert not poses.push(2.0, np.array([0.5, 0.0, 0.0]))  # step 2's odometry delivered after step 3's
    assert poses.stamps == [0.0, 1.0, 2.0, 3.0] and poses.lookup(2.0)[0] == 0.5
    assert poses.push(1.5, np.array([9.0, 0.0, 0.0]))  # late but far from its neighbours: a jump
    assert poses.stamps == [1.5]
    for t in (1.0, 2.0, 3.0):
        poses.push(t, np.array([0.0, 0.0, 0.0]))
    assert poses.push(1.0, np.zeros(3))  # a kept stamp again (a restarted sim's first steps): a new run


class AveragingMap:
    """A map that averages revisits, as the occupancy and acoustic maps do."""

    def __init__(self) -> None:
        self.value: float | None = None
        self.seen: list[float] = []

    def update(self, observation: float, pose) -> None:
        self.value = observation if self.value is None else 0.5 * self.value + 0.5 * observation
        self.seen.append(observation)

    def reset(self) -> None:
        self.value, self.seen = None, []


def feed_of(m: AveragingMap, published: list) -> MapFeed:
    return MapFeed(m, lambda t: published.append((t, m.value)))


def test_feed_publishes_after_each_integration_with_its_stamp():
    m, published = AveragingMap(), []
    feed = feed_of(m, published)
    feed.observation(0.0, 4.0)  # waits for its pose
    feed.observation(1.0, 8.0)
    assert published == []
    feed.pose(0.0, np.zeros(3))
    feed.pose(1.0, np.zeros(3))
    assert published == [(0.0, 4.0), (1.0, 6.0)]


def test_feed_integrates_a_stamp_once_and_republishes_the_latest():
    m, published = AveragingMap(), []
    feed = feed_of(m, published)
    for t, v in ((0.0, 4.0), (1.0, 8.0)):
        feed.pose(t, np.zeros(3))
        feed.observation(t, v)
    feed.observation(1.0, 8.0)  # the step published again
    feed.observation(0.0, 4.0)  # an old one again: ignored, not republished
    assert m.seen == [4.0, 8.0] and m.value == 6.0 and feed.duplicates == 2
    assert published == [(0.0, 4.0), (1.0, 6.0), (1.0, 6.0)]


def test_new_episode_announced_after_its_first_step_keeps_that_step():
    m, published = AveragingMap(), []
    feed = feed_of(m, published)
    feed.pose(5.0, np.zeros(3))
    feed.observation(5.0, 1.0)  # the old episode's last step
    feed.pose(6.0, np.ones(3))
    feed.observation(6.0, 3.0)  # the new episode's first step, before its announcement
    assert m.value == 2.0
    assert feed.new_episode(6.0)
    assert m.seen == [3.0] and m.value == 3.0 and published[-1] == (6.0, 3.0)
    assert feed.new_episode(6.0) is False  # the map is the new episode's already: left alone
    assert m.seen == [3.0]


def test_new_episode_announced_first_starts_from_its_first_step():
    m, published = AveragingMap(), []
    feed = feed_of(m, published)
    feed.pose(5.0, np.zeros(3))
    feed.observation(5.0, 1.0)
    feed.observation(6.0, 3.0)  # waits for its pose: kept through the announcement
    assert feed.new_episode(6.0)
    assert m.value is None and feed.poses.stamps == []
    feed.pose(6.0, np.ones(3))
    assert m.seen == [3.0] and published[-1] == (6.0, 3.0)


def test_an_odometry_jump_starts_a_new_map_and_forgets_the_integrated_stamps():
    m, published = AveragingMap(), []
    feed = feed_of(m, published)
    feed.pose(0.0, np.zeros(3))
    feed.observation(0.0, 4.0)
    assert feed.pose(0.5, np.array([10.0, 0.0, 0.0]))
    assert m.value is None
    feed.pose(0.0, np.zeros(3))  # time went back (a bag looped): the same stamps are new again
    feed.observation(0.0, 4.0)
    assert m.seen == [4.0]


def test_episode_gate_holds_stamps_until_their_episode_is_announced() -> None:
    from avgen_perception.sync import EpisodeGate

    gate = EpisodeGate()
    assert gate.known(5.0) and not gate.before_start(0.0)  # no statuses (a robot): act at once
    assert gate.status("a", 10.0, 0) == 10.0  # a new episode starting at t = 10
    assert gate.status("a", 12.0, 2) is None  # the same episode, two steps later
    assert gate.known(12.0) and not gate.known(13.0)  # t = 13 arrived before its status
    assert gate.before_start(9.0) and not gate.before_start(10.0)
    # a status first seen mid-episode still gives the episode's start (one second per step)
    assert gate.status("b", 20.0, 3) == 17.0
    assert gate.known(13.0) and gate.before_start(16.0) and not gate.before_start(17.0)
