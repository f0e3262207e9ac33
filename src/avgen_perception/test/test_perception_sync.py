"""Pairing observations with odometry by stamp."""

from __future__ import annotations

import numpy as np

from avgen_perception.sync import Pairing, PoseBuffer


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
