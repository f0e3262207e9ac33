"""Message fuzzing (issue 23, item 2): every node's inputs get malformed messages mixed with valid
ones (fuzz.Corpus: wrong lengths and shapes, NaN / Inf, huge arrays, wrong encodings, out-of-range
enums and indices, stamps backwards and far in the future, odometry jumps).

- In-process (most of the count, seconds): each node's conversion and core calls accept a message
  or refuse it with an AvgenError naming the reason, never another exception.
- Over DDS, the nodes run as a user runs them: after a burst they are alive, logged no traceback,
  their warnings are rate-limited (a few lines per cause, with the count of the repeats), and a
  valid input sent afterwards is still processed on time: occupancy_node and acoustic_node map a
  valid step as their cores do, planner_node answers a valid waypoint with the core's action and
  a plan, policy_node decides on a valid step as its core does, sim_node resets and steps on
  valid requests, navigator_node runs a valid FindSound goal to the episode's own end. The last
  four share one process each for all their cases (fuzz_graph.py), started with the module.

The quick variants run in ``make test``; the ``faults``-marked ones send thousands per node.
"""

from __future__ import annotations

import re
import time
from collections import Counter
from collections.abc import Iterator

import fuzz
import fuzz_handlers as handlers
import numpy as np
import pytest
from fuzz import SAME_SCENE, Corpus, run_core
from fuzz_graph import ABORTED, SUCCEEDED, FuzzGraph, stamp_of
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph import NodeProcess, Probe
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from avgen_msgs.action import FindSound
from avgen_msgs.msg import AcousticGrid, BinauralAudio, DecisionRequest, DiscreteAction, EpisodeStatus
from avgen_msgs.srv import ResetEpisode
from avgen_perception.acoustic_map import AcousticMap
from avgen_perception.occupancy import OccupancyMap
from avgen_planner.decision import REASON_EPISODE_START, DecisionLoop
from avgen_planner.planner import STOP_INDEX
from avgen_ros import convert, qos
from avgen_ros.node import warning_cause

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def check(part: str, counts: fuzz.Counts, refusals: bool = True) -> None:
    fuzz.record(part, counts.sent, len(counts.crashes))
    print(f"{part}: {counts.sent} fuzzed, {counts.accepted} accepted, {counts.refused} refused, "
          f"{len(counts.crashes)} crashes")  # fmt: skip
    assert not counts.crashes, "\n".join(counts.crashes[:5])
    assert counts.accepted > counts.sent // 10  # the valid ones (and the harmless malformed ones) went in
    assert not refusals or counts.refused > counts.sent // 10


# -- in-process --------------------------------------------------------------------------------
CORE = {  # node: (messages, the corpus streams of its inputs)
    "occupancy_node": (4000, lambda c: {"depth": c.depth, "odom": c.odom, "episode": c.episode_status}),
    "acoustic_node": (4000, lambda c: {"audio": c.audio, "odom": c.odom, "episode": c.episode_status}),
    "planner_node": (
        3000,
        lambda c: {"occupancy": c.occupancy, "odom": c.odom, "episode": c.episode_status, "waypoint": c.waypoint},
    ),
    "navigator_node": (3000, lambda c: {"episode": c.episode_status, "waypoint": c.waypoint}),
}


@pytest.mark.parametrize("node", sorted(CORE))
def test_core_accepts_or_refuses_every_message(node: str) -> None:
    n, streams = CORE[node]
    corpus = Corpus(seed=23)
    counts = run_core(getattr(handlers, node)(), handlers.interleave(streams(corpus), n, corpus.step))
    check(f"{node} (core)", counts, refusals=node != "navigator_node")  # it only reads statuses


@pytest.mark.parametrize(("checkpoint", "n"), [("av_gen", 1500), ("av_nav", 600)])
def test_core_policy_accepts_or_refuses_every_message(checkpoint: str, n: int) -> None:
    from avgen_policy.runner import PolicyRunner

    runner = PolicyRunner(checkpoint)
    c = Corpus(seed=23)
    streams = {"audio": c.audio, "episode": c.episode_status}
    if runner.waypoints:
        streams |= {"odom": c.odom, "occupancy": c.occupancy, "acoustic": c.acoustic, "request": c.decision_request}
    else:
        streams["depth"] = c.depth
    check(
        f"policy_node {checkpoint} (core)",
        run_core(handlers.policy_node(runner), handlers.interleave(streams, n, c.step)),
    )


def test_core_sim_accepts_or_refuses_every_action_and_reset() -> None:
    from avgen_sim.simloop import SimulationLoop

    sim = SimulationLoop()
    sim.reset(sim.episode_for("benchmark", "test_unheard", 0))
    c = Corpus(seed=23, valid_share=0.1)
    messages = handlers.interleave({"action": c.action, "reset": c.reset_request}, 600, c.step, every=2)
    check("sim_node (core)", run_core(handlers.sim_node(sim), messages))


def test_warnings_are_one_line_per_cause_with_a_count() -> None:
    assert warning_cause("depth image is 64x65, expected 128x128") == warning_cause("depth image is 3x0, expected 1x2")
    assert warning_cause("depth encoding 'rgb8' is not supported") == warning_cause(
        "depth encoding 'x' is not supported"
    )
    assert warning_cause("odometry pose contains NaN or Inf") != warning_cause("audio contains NaN or Inf samples")


# -- over DDS ----------------------------------------------------------------------------------
def warning_lines(log: str) -> Counter:
    """Lines of each warning cause in a node's log."""
    return Counter(
        warning_cause(line.split("]: ", 1)[1]) for line in log.splitlines() if "[WARN]" in line and "]: " in line
    )


def assert_rate_limited(log: str, seconds: float, period: float = 5.0) -> None:
    """At most one line per cause per ``period`` (+1 for the flush of the count, +1 slack), and a
    repeated cause's later lines carry the count."""
    assert "Traceback" not in log, log[-3000:]
    allowed = 2 + int(seconds / period) * 2
    for cause, n in warning_lines(log).items():
        assert n <= allowed, f"{n} lines of {cause!r} in {seconds:.0f} s (at most {allowed})"
    counted = [line for line in log.splitlines() if "more since the last report)" in line]
    repeated = [c for c, n in warning_lines(log).items() if n > 1]
    assert not repeated or counted, "repeated warnings without a count"


def keep(maps: dict, t: float, msg, last: int = 8) -> None:
    """Keep the ``last`` maps received (160 KB each: a long run must not hold all of them)."""
    maps[t] = msg
    while len(maps) > last:
        del maps[next(iter(maps))]


class Perception:
    """occupancy_node and acoustic_node, fed a fuzz stream paced by valid steps (sensor QoS is best
    effort with depth 5: a step's fuzz is a few messages, then the valid step whose maps are waited
    for, so the burst is handled instead of overwritten)."""

    def __init__(self, tmp_path) -> None:
        args = ("-p", "use_sim_time:=false")
        self.occ = NodeProcess("avgen_perception", "occupancy_node", *args, log_dir=tmp_path)
        self.aco = NodeProcess("avgen_perception", "acoustic_node", *args, log_dir=tmp_path)
        self.probe = Probe("fuzzer")
        n = self.probe.node
        self.depth = n.create_publisher(Image, "/camera/depth/image_raw", RELIABLE)
        self.odom = n.create_publisher(Odometry, "/odom", RELIABLE)
        self.audio = n.create_publisher(BinauralAudio, "/avgen/audio", RELIABLE)
        self.episode = n.create_publisher(EpisodeStatus, "/avgen/episode", qos.COMMAND)
        self.grids: dict[float, OccupancyGrid] = {}
        self.acoustic: dict[float, AcousticGrid] = {}
        n.create_subscription(OccupancyGrid, "/avgen/occupancy", self._grid, qos.MAP)
        n.create_subscription(AcousticGrid, "/avgen/acoustic_map", self._acoustic, qos.MAP)
        self.probe.wait_for_subscribers(self.depth, timeout=60)
        self.probe.wait_for_subscribers(self.audio, timeout=60)
        self.probe.wait_for_subscribers(self.odom, 2, timeout=60)
        self.probe.wait_for_subscribers(self.episode, 2, timeout=60)

    def _grid(self, m: OccupancyGrid) -> None:
        keep(self.grids, convert.seconds(m.header.stamp), m)

    def _acoustic(self, m: AcousticGrid) -> None:
        keep(self.acoustic, convert.seconds(m.header.stamp), m)

    def valid_step(self, c: Corpus, t: float, pose: np.ndarray, timeout: float = 10.0) -> float:
        """Send a valid step until both maps of stamp ``t`` are out; the seconds it took."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            self.odom.publish(c.odom_valid(t, pose))
            self.depth.publish(c.depth_valid(t))
            self.audio.publish(c.audio_valid(t))
            if self.probe.spin_until(lambda: t in self.grids and t in self.acoustic, 1.0):
                return time.monotonic() - t0
        raise AssertionError(f"no maps for the valid step {t} within {timeout} s")

    def close(self) -> None:
        self.probe.close()
        self.occ.stop()
        self.aco.stop()


def fuzz_perception(tmp_path, steps: int, per_step: int = 3) -> None:
    graph = Perception(tmp_path)
    c = Corpus(seed=7, valid_share=0.0, huge_share=0.02)
    sent, start, latencies = 0, time.monotonic(), []
    try:
        graph.valid_step(c, c.t, c.pose, timeout=30.0)  # the nodes are up and mapping
        for _ in range(steps):
            for _ in range(per_step):  # at most the subscriptions' depth (5) per topic
                graph.depth.publish(c.depth()[1])
                graph.audio.publish(c.audio()[1])
                graph.odom.publish(c.odom()[1])
                sent += 3
            if c.rng.random() < 0.1:
                graph.episode.publish(c.episode_status()[1])
                sent += 1
            c.step()
            latencies.append(graph.valid_step(c, c.t + 0.5, c.pose))
        # A valid step after the burst, with a jump to a new map: exactly what the cores compute.
        t, pose = c.t + 1000.5, c.pose + np.array([50.0, 0.0, 0.0])
        graph.valid_step(c, t, pose)
        assert graph.occ.alive() and graph.aco.alive()
        occ_log, aco_log = graph.occ.log(), graph.aco.log()
    finally:
        graph.close()
    fuzz.record("occupancy_node + acoustic_node (DDS)", sent, 0)
    seconds = time.monotonic() - start
    print(f"perception DDS: {sent} fuzzed in {seconds:.1f} s, valid step p50 {np.median(latencies):.3f} s")
    occupancy, acoustic = OccupancyMap(), AcousticMap()
    occupancy.update(convert.msg_to_depth(c.depth_valid(t)), pose)
    acoustic.update(convert.msg_to_audio(c.audio_valid(t)), pose)
    assert np.array_equal(convert.msg_to_occupancy(graph.grids[t]), occupancy.to_grid_values())
    values = convert.msg_to_acoustic(graph.acoustic[t])
    assert np.array_equal(np.isnan(values), np.isnan(acoustic.values))
    assert np.allclose(np.nan_to_num(values), np.nan_to_num(acoustic.values))
    for log in (occ_log, aco_log):
        assert_rate_limited(log, seconds)
    assert "depth image dropped" in occ_log and "audio dropped" in aco_log
    assert max(latencies) < 10.0


@pytest.mark.dds
def test_perception_nodes_survive_a_fuzz_burst(tmp_path) -> None:
    fuzz_perception(tmp_path, steps=60)


@pytest.mark.dds
@pytest.mark.faults
def test_perception_nodes_survive_a_long_fuzz_run(tmp_path) -> None:
    fuzz_perception(tmp_path, steps=500)


# -- planner_node, policy_node, sim_node, navigator_node over DDS -------------------------------
@pytest.fixture(scope="module", autouse=True)
def graph(request: pytest.FixtureRequest, tmp_path_factory) -> Iterator[FuzzGraph | None]:
    """One process of each node type for all of this module's cases that use it, started together
    when the module starts (their start-up, ~15 s on a busy machine, is most of the cost: it
    overlaps the in-process cases) and stopped with the module; None when no selected case
    uses it."""
    used = [
        item
        for item in request.session.items
        if item.module is request.module and "graph" in item.fixturenames and not item.get_closest_marker("skip")
    ]
    if not used:
        yield None
        return
    g = FuzzGraph(tmp_path_factory.mktemp("fuzz_graph"))
    try:
        yield g
    finally:
        g.close()


def first_navigable(request: DecisionRequest) -> int:
    """The waypoint a policy could pick: the first navigable cell that is not STOP (else STOP)."""
    return next((i for i, ok in enumerate(request.navigable) if ok and i != STOP_INDEX), STOP_INDEX)


def fuzz_planner(graph: FuzzGraph, steps: int, per_step: int = 2) -> None:
    d = graph.driver("planner_node")
    c = Corpus(seed=11, valid_share=0.0, huge_share=0.02)
    sent, start, latencies = 0, time.monotonic(), []
    t0 = c.t + 0.5  # the valid steps' stamps are the fuzz stream's + 0.5: they never collide

    def answers(request: DecisionRequest) -> None:
        """Malformed answers to the pending request, before the valid one."""
        nonlocal sent
        for _ in range(per_step):
            msg = c.waypoint(request.request_id)[1]
            msg.request_id = request.request_id if c.rng.random() < 0.7 else msg.request_id
            d.waypoint.publish(msg)
            sent += 1

    def status(t: float, episode_id: str = "valid/0", first: float = t0) -> EpisodeStatus:
        msg = EpisodeStatus(episode_id=episode_id, step=round(t - first), max_steps=10**6)
        msg.header.stamp = convert.stamp(t)
        return msg

    d.valid_step(c, t0, c.pose, status(t0), first_navigable, timeout=30.0)
    request_id = d.requests.items[-1].request_id if d.requests.items else 1
    for _ in range(steps):
        for _ in range(per_step):  # at most the subscriptions' depth per topic
            d.occupancy.publish(c.occupancy()[1])
            d.odom.publish(c.odom()[1])
            d.waypoint.publish(c.waypoint(request_id)[1])
            sent += 3
        if c.rng.random() < 0.2:
            d.episode.publish(c.episode_status()[1])
            sent += 1
        c.step()
        t1 = time.monotonic()
        request, _, _ = d.valid_step(c, c.t + 0.5, c.pose, status(c.t + 0.5), first_navigable, answers)
        latencies.append(time.monotonic() - t1)
        request_id = request.request_id if request is not None else request_id
    # After the burst, a new episode: the planner asks for a waypoint and answers it with what the
    # core computes on the same map, pose and waypoint.
    t = c.t + 1000.5
    pose = np.zeros(3)
    request, index, action = d.valid_step(c, t, pose, status(t, "valid/after", t), first_navigable)
    assert request is not None and request.reason == REASON_EPISODE_START, request
    assert d.probe.spin_until(lambda: bool(d.plans.stamped(t)), 5.0), "no plan for the valid waypoint"
    assert graph.alive("planner_node")
    fuzz.record("planner_node (DDS)", sent, 0)
    grid = c.occupancy_valid(t)
    core = DecisionLoop()
    occupancy = OccupancyMap.from_grid_values(
        convert.msg_to_occupancy(grid), grid.info.resolution, convert.grid_origin(grid)
    )
    asked = core.on_step(t, occupancy, pose, 0.0)
    assert list(asked.request.navigable) == list(request.navigable)
    assert action.action == core.on_waypoint(asked.request.request_id, index, 0.0).action
    print(f"planner_node DDS: {sent} fuzzed in {time.monotonic() - start:.1f} s, valid step p50 "
          f"{np.median(latencies):.3f} s")  # fmt: skip
    log = graph.log("planner_node")
    assert_rate_limited(log, graph.seconds())
    assert "occupancy grid dropped" in log and "waypoint dropped" in log and "odometry dropped" in log
    assert max(latencies) < 10.0


def fuzz_policy(graph: FuzzGraph, steps: int, per_step: int = 2) -> None:
    from avgen_policy.runner import PolicyRunner

    d = graph.driver("policy_node")
    c = Corpus(seed=13, valid_share=0.0, huge_share=0.02)
    sent, start, latencies = 0, time.monotonic(), []
    first = c.t + 0.5
    d.valid_step(c, first, 1, "valid/0", 0, timeout=30.0)
    for i in range(steps):
        for _ in range(per_step):
            for pub, make in (
                (d.audio, c.audio), (d.odom, c.odom), (d.occupancy, c.occupancy), (d.acoustic, c.acoustic),
            ):  # fmt: skip
                pub.publish(make()[1])
                sent += 1
        for pub, make, share in ((d.request, c.decision_request, 0.5), (d.episode, c.episode_status, 0.2)):
            if c.rng.random() < share:
                pub.publish(make()[1])
                sent += 1
        c.step()
        t1 = time.monotonic()
        d.valid_step(c, c.t + 0.5, 2 + i, "valid/0", round(c.t + 0.5 - first))
        latencies.append(time.monotonic() - t1)
    # After the burst, the first decision of a new episode: the waypoint the core decides.
    t = c.t + 1000.5
    answer = d.valid_step(c, t, 10**6, "valid/after", 0)
    assert graph.alive("policy_node")
    fuzz.record("policy_node (DDS)", sent, 0)
    runner = PolicyRunner("av_gen")
    grid, acoustic = c.occupancy_valid(t), c.acoustic_valid(t)
    occupancy = OccupancyMap.from_grid_values(
        convert.msg_to_occupancy(grid), grid.info.resolution, convert.grid_origin(grid)
    )
    pose = convert.odom_to_pose(c.odom_valid(t))
    obs = runner.observation(
        convert.msg_to_audio(c.audio_valid(t), 16000), pose, occupancy, convert.msg_to_acoustic(acoustic),
        acoustic.info.resolution, np.ones(81, bool),
    )  # fmt: skip
    assert answer.index == runner.decide(obs, pose).index
    print(f"policy_node DDS: {sent} fuzzed in {time.monotonic() - start:.1f} s, valid step p50 "
          f"{np.median(latencies):.3f} s")  # fmt: skip
    log = graph.log("policy_node")
    assert_rate_limited(log, graph.seconds())
    assert "audio dropped" in log and "acoustic map dropped" in log and "occupancy grid dropped" in log
    assert max(latencies) < 10.0


def fuzz_sim(graph: FuzzGraph, rounds: int) -> None:
    d = graph.driver("sim_node")
    c = Corpus(seed=17, valid_share=0.0)
    sent, start, latencies, answers = 0, time.monotonic(), [], Counter()
    episodes = iter(range(10**6))

    def valid_reset() -> str:
        r = d.reset(ResetEpisode.Request(mode=0, split="test_unheard", index=SAME_SCENE[next(episodes) % 4]))
        assert r.success, r.message
        assert d.probe.spin_until(lambda: d.current(r.episode_id) is not None, 10.0), "no status after a reset"
        return r.episode_id

    episode = valid_reset()
    for _ in range(rounds):
        status = d.current(episode)
        c.t = stamp_of(status)  # the fuzz's "current" stamp is the sim's
        for _ in range(8):
            d.action.publish(c.action()[1])
            sent += 1
        resets = [c.reset_request()[1] for _ in range(3)]
        calls = [d.reset_client.call_async(r) for r in resets]
        if c.rng.random() < 0.1:
            calls.append(d.stop_client.call_async(Trigger.Request()))
        sent += len(calls)
        assert d.probe.spin_until(lambda calls=calls: all(f.done() for f in calls), 30.0), (
            "sim_node answered no service call"
        )
        for f, req in zip(calls, [*resets, None], strict=False):
            r = f.result()
            assert r.message, r
            if req is not None:  # every fuzzed reset is malformed, but a string ends at a NUL on the wire
                assert not r.success or "\x00" in req.split + req.map_yaml + req.sound, (req, r)
                answers[warning_cause(r.message)] += 1
        status = d.current(episode)
        if status.state != EpisodeStatus.STATE_RUNNING:  # stopped (or ended by a fuzzed action)
            episode = valid_reset()
            continue
        # A valid action at the current step: the sim steps (a fuzzed one may have stepped first).
        t1, s = time.monotonic(), stamp_of(status)
        msg = DiscreteAction(action=DiscreteAction.TURN_LEFT)
        msg.header.stamp = convert.stamp(s)
        d.action.publish(msg)
        assert d.probe.spin_until(lambda e=episode, s=s: stamp_of(d.current(e)) > s, 10.0), "the sim did not step"
        latencies.append(time.monotonic() - t1)
    # After the burst: a valid reset starts an episode and a valid action is applied to it.
    episode = valid_reset()
    s = stamp_of(d.current(episode))
    msg = DiscreteAction(action=DiscreteAction.TURN_RIGHT)
    msg.header.stamp = convert.stamp(s)
    d.action.publish(msg)
    assert d.probe.spin_until(lambda: d.current(episode).step == 1, 10.0)
    assert list(d.current(episode).actions) == [DiscreteAction.TURN_RIGHT]
    assert graph.alive("sim_node")
    fuzz.record("sim_node (DDS)", sent, 0)
    print(f"sim_node DDS: {sent} fuzzed in {time.monotonic() - start:.1f} s, reset answers {dict(answers)}")

    def warned() -> bool:
        log = graph.log("sim_node")
        return "reset refused" in log and "action dropped" in log

    assert d.probe.spin_until(warned, 10.0), graph.log("sim_node")[-3000:]
    assert_rate_limited(graph.log("sim_node"), graph.seconds())
    assert not latencies or max(latencies) < 10.0


def fuzz_navigator(graph: FuzzGraph, goals: int) -> None:
    d = graph.driver("navigator_node")
    c = Corpus(seed=19, valid_share=0.0)
    valid = Corpus(seed=19, valid_share=1.0)
    sent, start, outcomes = 0, time.monotonic(), Counter()
    for i in range(goals):
        cause, goal = (valid if i % 4 == 1 else c).find_sound_goal(timeout=30.0)
        handle = d.send(goal)
        sent += 1
        if not handle.accepted:  # only while one runs: none does now
            raise AssertionError(f"goal {cause} rejected while none ran")
        if cause in ("valid",):
            episode = f"test_unheard/{goal.index:04d}"
            assert d.probe.spin_until(lambda e=episode: d.sim.current(e) is not None, 20.0), "the goal started nothing"
            second = d.send(c.find_sound_goal()[1])  # one goal at a time: a second one is rejected
            sent += 1
            assert not second.accepted
            if c.rng.random() < 0.5:
                status, result = d.finish(handle, episode)
            else:
                cancel = handle.cancel_goal_async()
                assert d.probe.spin_until(cancel.done, 10.0)
                status, result = d.result(handle)
        else:
            status, result = d.result(handle)
            assert status == ABORTED, (cause, status, result)
            refused = "goal refused" if cause.startswith("timeout") and cause != "timeout tiny" else "reset failed"
            assert result.reason.startswith(refused) or "\x00" in goal.split or cause == "timeout tiny", result
        assert result.reason, (cause, result)
        outcomes[(cause, warning_cause(result.reason))] += 1
        for _ in range(3):  # cancels of goals nobody sent, statuses and waypoints of no goal
            future = d.cancel.call_async(c.cancel_request()[1])
            assert d.probe.spin_until(future.done, 10.0), "no answer to a cancel"
            assert not future.result().goals_canceling, future.result()
            d.episode.publish(c.episode_status()[1])
            d.waypoint.publish(c.waypoint()[1])
            d.heartbeat.publish(c.heartbeat()[1])
            sent += 4
    # After the burst: a valid goal is accepted and ends with the episode's own reason.
    d.wait_for_sim_heartbeats()
    handle = d.send(FindSound.Goal(mode=0, split="test_unheard", index=44, timeout=60.0))
    assert handle.accepted
    status, result = d.finish(handle, "test_unheard/0044")
    assert status in (SUCCEEDED, ABORTED) and result.reason in ("success", "wrong_stop"), result
    assert graph.alive("navigator_node") and graph.alive("sim_node")
    fuzz.record("navigator_node (DDS)", sent, 0)
    print(f"navigator_node DDS: {sent} fuzzed in {time.monotonic() - start:.1f} s")
    for (cause, reason), n in sorted(outcomes.items()):
        print(f"  {n:4d} {cause}: {reason}")
    log = graph.log("navigator_node")
    assert_rate_limited(log, graph.seconds())
    assert "one is running" in log


@pytest.mark.dds
def test_planner_node_survives_a_fuzz_burst(graph) -> None:
    fuzz_planner(graph, steps=30)


@pytest.mark.dds
def test_policy_node_survives_a_fuzz_burst(graph) -> None:
    fuzz_policy(graph, steps=30)


@pytest.mark.dds
def test_sim_node_survives_a_fuzz_burst(graph) -> None:
    fuzz_sim(graph, rounds=15)


@pytest.mark.dds
def test_navigator_node_survives_a_fuzz_burst(graph) -> None:
    fuzz_navigator(graph, goals=12)


@pytest.mark.dds
@pytest.mark.faults
def test_planner_node_survives_a_long_fuzz_run(graph) -> None:
    fuzz_planner(graph, steps=400)


@pytest.mark.dds
@pytest.mark.faults
def test_policy_node_survives_a_long_fuzz_run(graph) -> None:
    fuzz_policy(graph, steps=400)


@pytest.mark.dds
@pytest.mark.faults
def test_sim_node_survives_a_long_fuzz_run(graph) -> None:
    fuzz_sim(graph, rounds=300)


@pytest.mark.dds
@pytest.mark.faults
def test_navigator_node_survives_a_long_fuzz_run(graph) -> None:
    fuzz_navigator(graph, goals=250)


def test_summary_line(request: pytest.FixtureRequest) -> None:
    """Last in this file (``make test`` runs a file on one worker, in order): the acceptance line
    over what ran, on the terminal (the session's "fault summary" section, conftest.py) and here."""
    line = fuzz.summary_line() or "fuzzed messages: 0 crashes: 0"
    print(line)
    request.node.user_properties.append(("fault summary", line))
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if reporter is not None and capture is not None:  # none on an xdist worker: the property carries it
        with capture.global_and_fixture_disabled():
            reporter.write_line("")
            reporter.write_line(line)
    assert re.match(r"fuzzed messages: \d+ crashes: 0\b", line), line
