"""Message fuzzing (issue 23, item 2): every node's inputs get malformed messages mixed with valid
ones (fuzz.Corpus: wrong lengths and shapes, NaN / Inf, huge arrays, wrong encodings, out-of-range
enums and indices, stamps backwards and far in the future, odometry jumps).

- In-process (most of the count, seconds): each node's conversion and core calls accept a message
  or refuse it with an AvgenError naming the reason, never another exception.
- Over DDS, the nodes run as a user runs them: after a burst they are alive, logged no traceback,
  their warnings are rate-limited (a few lines per cause, with the count of the repeats), and a
  valid step sent afterwards is still processed (the map equals the core's) on time.

The quick variants run in ``make test``; the ``faults``-marked ones send thousands per node.
"""

from __future__ import annotations

import re
import time
from collections import Counter

import fuzz
import fuzz_handlers as handlers
import numpy as np
import pytest
from fuzz import Corpus, run_core
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph import NodeProcess, Probe
from sensor_msgs.msg import Image

from avgen_msgs.msg import AcousticGrid, BinauralAudio, EpisodeStatus
from avgen_perception.acoustic_map import AcousticMap
from avgen_perception.occupancy import OccupancyMap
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
