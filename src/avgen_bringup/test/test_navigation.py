"""The FindSound bookkeeping: feedback from statuses and waypoints, the result of an ended
episode, and of one stopped early."""

from __future__ import annotations

import math
from types import SimpleNamespace

from avgen_bringup.navigation import MAX_WRITERS, EpisodeTracker, RestartWatch, goal_problem


def status(episode_id="test_unheard/0000", step=0, state=0, reason="", **kw):
    fields = {"path_length": 0.0, "spl": 0.0, "soft_spl": 0.0, "sna": 0.0, "distance_to_goal": 7.5, "collisions": 0}
    return SimpleNamespace(episode_id=episode_id, step=step, state=state, reason=reason, **{**fields, **kw})


def test_feedback_follows_the_episode_and_ignores_others():
    t = EpisodeTracker("test_unheard/0000")
    assert not t.status(status("test_unheard/0099", step=40))  # the previous episode, still published
    assert t.status(status(step=3, path_length=1.0))
    t.waypoint(1, 2.0, 0.5)
    t.waypoint(1, 2.0, 0.5)  # the answer to a retried request: one decision
    t.waypoint(2, 3.0, 1.0)
    assert t.status(status(step=9, path_length=4.0))
    assert not t.status(status(step=5, path_length=2.0))  # late and older: no news
    p = t.progress
    assert (p.steps, p.decisions, p.distance_travelled, p.waypoint) == (9, 2, 4.0, (3.0, 1.0))
    assert not t.finished


def test_result_of_an_ended_episode():
    t = EpisodeTracker("test_unheard/0000")
    t.status(status(step=20, state=1, reason="success", spl=0.8, soft_spl=0.85, sna=0.7, distance_to_goal=0.0))
    assert t.finished
    o = t.outcome()
    assert o.success and o.reason == "success" and (o.spl, o.soft_spl, o.sna, o.actions) == (0.8, 0.85, 0.7, 20)
    t.waypoint(9, 1.0, 1.0)  # after the end: not counted
    assert t.progress.decisions == 0
    failed = EpisodeTracker("e")
    failed.status(status("e", step=500, state=2, reason="max_steps", distance_to_goal=3.0))
    o = failed.outcome()
    assert not o.success and o.reason == "max_steps" and o.distance_to_goal == 3.0 and o.actions == 500


def test_result_of_a_stopped_episode_says_why_and_claims_no_success():
    t = EpisodeTracker("e")
    t.status(status("e", step=12, distance_to_goal=4.0, spl=0.9))
    o = t.outcome("canceled")
    assert (o.success, o.spl, o.reason, o.actions, o.distance_to_goal) == (False, 0.0, "canceled", 12, 4.0)
    nothing = EpisodeTracker("e").outcome("timeout after 5 s")
    assert nothing.reason == "timeout after 5 s" and nothing.actions == 0 and math.isnan(nothing.distance_to_goal)


def test_a_goal_whose_timeout_is_not_a_number_of_seconds_is_refused_with_the_reason():
    """NaN used to mean the default silently, Inf a goal that never times out (found by fuzzing
    navigator_node); 0 is the navigator's default."""
    assert goal_problem(0.0) is None and goal_problem(30.0) is None and goal_problem(1e-300) is None
    for bad in (math.nan, math.inf, -math.inf, -1.0):
        assert "timeout must be a finite number of seconds" in goal_problem(bad)


def test_a_restart_is_seen_in_the_heartbeat_sequence_beyond_a_late_delivery():
    w = RestartWatch(slack=4)
    assert not any(w.beat(s) for s in range(0, 40))
    assert not w.beat(37)  # a late beat of the same process
    assert w.beat(3)  # counting from 0 again: a new process
    assert not any(w.beat(s) for s in range(4, 9))


def test_a_restart_after_a_short_lived_process_is_seen_in_the_graph():
    """The campaign's two hangs: sim_node killed a few seconds after its own restart. Of that
    process the navigator heard beats 0-5; the next one's first heard beat was 6, not below them,
    so the sequence missed the restart while its new writer appeared in the graph."""
    w = RestartWatch(slack=4)
    assert not w.writers([])  # nothing discovered yet
    assert not w.writers([[1] * 16])  # the first writer is the node's start, not a restart
    assert not any(w.beat(s) for s in range(0, 6))
    assert not w.writers([[1] * 16])
    assert not w.beat(6)  # the next process's first heard beat: the sequence cannot tell
    assert w.writers([[1] * 16, [2] * 16])  # the dead writer lingers in the graph; a new one appeared
    assert not w.writers([[2] * 16])
    assert not w.writers([[1] * 16, [2] * 16])  # a known writer coming back is no restart
    for n in range(3, 3 + 2 * MAX_WRITERS):  # many restarts: the memory stays bounded
        assert w.writers([[n % 256, n // 256] + [0] * 14])
    assert len(w._writers) == MAX_WRITERS
