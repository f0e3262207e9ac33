"""DecisionSync: policy_node decides once per stamp, on that stamp's inputs only, after the
episode of the stamp is known; retries and republished steps get the cached answer. StepSync:
planner_node acts on a grid with the pose of its stamp, once its episode is known."""

from __future__ import annotations

import numpy as np

from avgen_perception.sync import WAYPOINT_INPUTS, Decision, DecisionSync, Repeat, StepSync


def _feed(sync: DecisionSync, t: float, names=WAYPOINT_INPUTS) -> list:
    out = []
    for name in names:
        out += sync.add(name, t, f"{name}@{t}")
    return out


def test_a_waypoint_decision_waits_for_the_request_and_every_input_of_its_stamp():
    sync = DecisionSync(waypoints=True)
    assert sync.request(7, 3.0, "req") == []  # nothing of t=3 yet
    out = []
    for name in WAYPOINT_INPUTS:
        assert out == [], f"decided before {name} arrived"
        out = sync.add(name, 3.0, f"{name}@3")
    _feed(sync, 4.0)  # inputs of another stamp do not mix in
    assert len(out) == 1 and isinstance(out[0], Decision)
    d = out[0]
    assert (d.stamp, d.request_id, d.request) == (3.0, 7, "req")
    assert d.inputs == {n: f"{n}@3" for n in WAYPOINT_INPUTS}


def test_a_waiting_request_names_what_it_still_waits_for():
    """policy_node says this when the planner asks again: a hop that never delivers is named."""
    sync = DecisionSync(waypoints=True)
    assert sync.waiting_for() == []  # nothing pending
    sync.episode("a", 0.0, 0)
    _feed(sync, 2.0, ("odom", "occupancy", "acoustic"))
    assert sync.request(4, 2.0, "req") == []
    assert sync.is_pending(4, 2.0) and not sync.is_pending(4, 3.0) and not sync.is_pending(5, 2.0)
    assert sync.waiting_for() == ["audio", "/avgen/episode"]  # no audio, and the status of t=2 is not in
    sync.episode("a", 2.0, 2)
    assert sync.waiting_for() == ["audio"]
    (d,) = sync.add("audio", 2.0, "audio@2")
    sync.answered(d, "waypoint")
    assert sync.waiting_for() == []


def test_a_retried_request_gets_the_same_answer_and_no_second_decision():
    sync = DecisionSync(waypoints=True)
    _feed(sync, 1.0)
    (d,) = sync.request(1, 1.0, "req")
    sync.answered(d, "waypoint 12")
    assert sync.pending is None
    assert sync.request(1, 1.0, "req") == [Repeat("waypoint 12")]
    assert _feed(sync, 1.0) == []  # inputs of that step arriving again decide nothing


def test_a_new_episode_forgets_only_what_is_stamped_before_its_start():
    sync = DecisionSync(waypoints=True)
    reset, _ = sync.episode("a", 0.0, 0)
    assert reset
    _feed(sync, 5.0, ("audio", "odom", "occupancy"))  # step 5 never completes (its acoustic map is lost)
    assert sync.request(1, 5.0, "old") == [] and sync.pending is not None
    _feed(sync, 9.0, ("audio", "odom"))  # the new episode's first step arrives before its status
    reset, ready = sync.episode("b", 9.0, 0)
    assert reset and ready == []
    assert sync.pending is None  # the old request is gone
    assert all(5.0 not in s for s in sync.streams.values())
    assert sync.streams["audio"] == {9.0: "audio@9.0"}  # kept: it belongs to the new episode
    _feed(sync, 9.0, ("occupancy", "acoustic"))
    (d,) = sync.request(1, 9.0, "new")
    assert d.stamp == 9.0 and d.request == "new"


def test_a_stamp_of_an_episode_not_yet_announced_waits_for_its_status():
    sync = DecisionSync(waypoints=True)
    sync.episode("a", 0.0, 0)
    _feed(sync, 1.0)
    assert sync.request(1, 1.0, "req") == []  # status of t=1 not in: the GRU may need a reset first
    reset, ready = sync.episode("a", 1.0, 1)
    assert not reset and len(ready) == 1 and ready[0].stamp == 1.0


def test_without_episode_statuses_every_stamp_is_known():
    sync = DecisionSync(waypoints=True)
    _feed(sync, 2.0)
    assert len(sync.request(3, 2.0, "req")) == 1


def test_an_unusable_input_is_dropped_and_the_request_stays_pending():
    sync = DecisionSync(waypoints=True)
    _feed(sync, 1.0)
    assert len(sync.request(1, 1.0, "req")) == 1
    sync.drop("occupancy", 1.0)  # the node could not read the grid
    assert sync.pending is not None
    (d2,) = sync.add("occupancy", 1.0, "fixed grid")
    assert d2.inputs["occupancy"] == "fixed grid"


def test_old_inputs_and_answers_are_forgotten_after_keep_s():
    sync = DecisionSync(waypoints=True, keep_s=2.0)
    for t in range(10):
        _feed(sync, float(t))
        (d,) = sync.request(t, float(t), "req")
        sync.answered(d, t)
    assert all(min(s) >= 7.0 for s in sync.streams.values())
    assert min(k[1] for k in sync.answers) >= 7.0


def test_av_nav_decides_every_step_once_and_repeats_a_republished_step():
    sync = DecisionSync(waypoints=False)
    assert sync.add("audio", 1.0, "a1") == []
    (d,) = sync.add("depth", 1.0, "d1")
    assert d.inputs == {"audio": "a1", "depth": "d1"} and d.request is None
    sync.answered(d, "action 1")
    assert sync.add("depth", 2.0, "d2") == []
    assert sync.add("audio", 1.0, "a1") == [Repeat("action 1")]  # the sim published step 1 again
    (d2,) = sync.add("audio", 2.0, "a2")
    assert d2.stamp == 2.0


def test_decisions_made_before_the_first_status_are_not_wiped_by_it():
    """A policy node that joined late hears the episode's status only after deciding on its first
    step: that decision already belongs to the episode, so its memory is kept."""
    sync = DecisionSync(waypoints=True)
    _feed(sync, 10.0)
    (d,) = sync.request(1, 10.0, "req")  # no status heard yet: every stamp counts as known
    sync.answered(d, "w1")
    reset, _ = sync.episode("a", 11.0, 1)  # episode "a" started at t=10: the decision was in it
    assert not reset
    _feed(sync, 20.0)
    sync.episode("a", 20.0, 10)
    (d,) = sync.request(2, 20.0, "req")
    sync.answered(d, "w2")
    reset, _ = sync.episode("b", 30.0, 0)  # a new episode after decisions of the old one
    assert reset
    reset, _ = sync.episode("c", 40.0, 0)  # no decision since the last reset: resetting is harmless
    assert reset


def test_a_restarted_simulator_resets_the_memory_and_forgets_the_ended_runs_stamps():
    """A sim_node killed at t=20 and restarted starts its clock at 0 again, maybe with the same
    episode id: the policy's memory is reset, and what the dead run left (stamped 15..20) is not
    mixed into the new run's decisions when its clock reaches those stamps."""
    sync = DecisionSync(waypoints=True)
    sync.episode("test_unheard/3", 0.0, 0)
    for t in range(15, 21):
        sync.episode("test_unheard/3", float(t), t)
        _feed(sync, float(t))
        (d,) = sync.request(t, float(t), "old")
        sync.answered(d, f"w{t}")
    _feed(sync, 21.0, ("audio", "odom"))  # a step the dead run never finished
    sync.request(21, 21.0, "old, unanswered")
    _feed(sync, 0.0, ("audio",))  # the new run's first audio, before its status
    reset, ready = sync.episode("test_unheard/3", 0.0, 0)  # the same episode id, started again
    assert reset and ready == [] and sync.gate.restarts == 1
    assert sync.pending is None and sync.answers == {}
    assert all(max(s, default=0.0) == 0.0 for s in sync.streams.values())
    assert sync.streams["audio"] == {0.0: "audio@0.0"}  # the new run's own input is kept
    for t in range(1, 18):  # the new run reaches the old stamps: each decision is on its own inputs
        sync.episode("test_unheard/3", float(t), t)
        assert sync.request(100 + t, float(t), "new") == []  # nothing of t in yet, not the dead run's
        inputs = {n: f"new {n}@{t}" for n in WAYPOINT_INPUTS}
        out = [o for n, v in inputs.items() for o in sync.add(n, float(t), v)]
        assert len(out) == 1 and out[0].inputs == inputs
        sync.answered(out[0], f"n{t}")
    reset, _ = sync.episode("test_unheard/3", 18.0, 18)  # forward again: the same run
    assert not reset and sync.gate.restarts == 1


def test_a_status_repeated_with_its_own_stamp_is_not_a_restart():
    sync = DecisionSync(waypoints=True)
    sync.episode("a", 5.0, 5)
    _feed(sync, 5.0)
    (d,) = sync.request(1, 5.0, "req")
    sync.answered(d, "w")
    reset, _ = sync.episode("a", 5.0, 5)  # the sim's republish of the same step
    assert not reset and sync.gate.restarts == 0
    assert sync.request(1, 5.0, "req") == [Repeat("w")]


# -- StepSync: the planner's side ------------------------------------------------------------------


def pose(x: float = 0.0) -> np.ndarray:
    return np.array([x, 0.0, 0.0])


def test_a_grid_is_acted_on_with_the_pose_of_its_stamp_once_its_episode_is_known():
    s = StepSync()
    reset, ready = s.episode("a", 0.0, 0, last_acted=None)
    assert reset and ready == []
    assert s.grid(0.0, "grid0") == []  # its pose is not in yet
    jumped, ready = s.odom(0.0, pose())
    assert not jumped and [(t, g) for t, g, _ in ready] == [(0.0, "grid0")]
    s.odom(1.0, pose(1.0))
    assert s.grid(1.0, "grid1") == []  # status of t=1 not in yet: deferred
    reset, ready = s.episode("a", 1.0, 1, last_acted=0.0)
    assert not reset and [(t, g) for t, g, _ in ready] == [(1.0, "grid1")]


def test_a_new_episode_forgets_older_steps_and_resets_unless_already_acted_on_in_it():
    s = StepSync()
    s.episode("a", 0.0, 0, None)
    s.odom(5.0, pose(0.5))
    s.grid(6.0, "old grid")  # waits for its pose (never comes: the episode ends)
    reset, _ = s.episode("b", 10.0, 0, last_acted=5.0)
    assert reset
    _, ready = s.odom(6.0, pose(0.6))
    assert ready == []  # the old grid was forgotten
    late = StepSync()  # a planner that joined late: acted on t=10 before it heard of episode b
    late.odom(10.0, pose())
    assert len(late.grid(10.0, "g")) == 1
    reset, _ = late.episode("b", 11.0, 1, last_acted=10.0)
    assert not reset


def test_a_restarted_clock_resets_the_planner_and_drops_the_ended_runs_steps():
    s = StepSync()
    s.episode("a", 0.0, 0, None)
    for t in range(10, 13):
        s.episode("a", float(t), t, last_acted=float(t - 1))
        s.odom(float(t), pose(0.1 * t))
        s.grid(float(t), f"old {t}")
    s.grid(13.0, "old 13, waiting for its pose")
    s.odom(0.0, pose())  # the new run's first pose, before its status
    reset, ready = s.episode("a", 0.0, 0, last_acted=12.0)
    assert reset and ready == []
    assert max(s.poses.stamps) == 0.0 and s.pairing.pending == {}
    assert [(t, g) for t, g, _ in s.grid(0.0, "new 0")] == [(0.0, "new 0")]
    s.episode("a", 13.0, 13, last_acted=0.0)
    _, ready = s.odom(13.0, pose(1.3))
    assert ready == []  # the dead run's grid of t=13 was forgotten, not paired with the new pose


def test_an_odometry_jump_is_reported():
    s = StepSync(max_jump=2.0)
    s.odom(0.0, pose(0.0))
    jumped, _ = s.odom(1.0, pose(5.0))
    assert jumped


def test_a_jump_drops_the_step_waiting_for_its_status():
    """A step of the old run waiting for its status (here one stamped far ahead) is not released
    when, much later, a status of that stamp comes: acted on, it made every real step stale for the
    planner (found by fuzzing planner_node)."""
    s = StepSync()
    s.episode("a", 0.0, 0, None)
    s.odom(2.0**31, pose())
    assert s.grid(2.0**31, "ahead") == []  # its episode is not known yet: deferred
    jumped, _ = s.odom(1.0, pose())  # time back: a new run
    assert jumped
    _, ready = s.episode("a", 2.0**31, 0, None)
    assert ready == []
