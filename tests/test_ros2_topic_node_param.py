"""The workspace's `ros2 topic | node | param` verbs against a live graph, with ros2cli's formats.

One peer node of this test process (its own Context, executor on a background thread) publishes
every avgen message type, a 20 Hz topic and a latched map, subscribes to what the tests
publish, and has parameters it reads at run time. The commands run as separate processes, as a
user runs them (the list and info verbs through the daemon they start, stopped at the end);
independent ones run concurrently to keep the file quick. Every wait is on a condition
(discovery, a message, a printed line) with a timeout.
"""

from __future__ import annotations

import math
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph import NodeProcess, Probe, SpunPeer, Streaming, daemon_fixture, peer_fixture, ros2
from rosgraph import ros2_all as run_concurrently
from std_msgs.msg import Int64

from avgen_msgs.msg import AcousticGrid, BinauralAudio, DecisionRequest, DiscreteAction, EpisodeStatus, Waypoint
from avgen_perception.occupancy import OccupancyMap
from avgen_planner.planner import STOP_INDEX, PlannerConfig, navigable_mask
from avgen_ros import convert, qos
from avgen_sim.episodes import load_split, resolve
from avgen_sim.navgraph import HEADING_YAW
from avgen_sim.world import SceneLibrary

pytestmark = pytest.mark.dds

PEER = "avgen_cli_peer"
SPIN = "15"  # --spin-time for lookups: the most a command waits for its topic / node (returns when found)
LIST_SPIN = "5"  # --spin-time for whole-graph listings (a fixed wait, as ros2cli's, where no daemon answers)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
HZ = 20.0

# What the peer publishes on /cli_test/<name>, and the YAML fields `echo` must print for it.
SAMPLES: dict[str, tuple[type, dict[str, Any]]] = {
    "binaural_audio": (
        BinauralAudio,
        {
            "header": {"stamp": {"sec": 11, "nanosec": 500}, "frame_id": "base_link"},
            "sample_rate": 16000,
            "channels": 2,
            "samples_per_channel": 4,
            "data": [0.5, -0.25, 0.125, 1.0, 0.0, -1.0, 0.75, 2.0],
        },
    ),
    "discrete_action": (DiscreteAction, {"header": {"stamp": {"sec": 12}, "frame_id": "base_link"}, "action": 2}),
    "waypoint": (
        Waypoint,
        {
            "header": {"frame_id": "odom"},
            "request_id": 9,
            "index": 41,
            "offset_forward": -1,
            "offset_left": 2,
            "spacing": 1.0,
            "target": {"x": 1.5, "y": -2.0, "z": 0.0},
            "stop": False,
        },
    ),
    "decision_request": (
        DecisionRequest,
        {"header": {"frame_id": "odom"}, "request_id": 7, "reason": 1, "navigable": [i % 3 == 0 for i in range(81)]},
    ),
    "acoustic_grid": (
        AcousticGrid,
        {
            "header": {"frame_id": "odom"},
            "info": {"resolution": 0.5, "width": 3, "height": 2, "origin": {"position": {"x": -1.5}}},
            "data": [0.5, math.nan, 1.0, 2.0, 0.25, 0.0],
        },
    ),
    "episode_status": (
        EpisodeStatus,
        {
            "episode_id": "test_unheard/17",
            "scene_id": "home-v1-00003",
            "sound_id": "phone",
            "state": 1,
            "reason": "success",
            "step": 42,
            "max_steps": 500,
            "collisions": 3,
            "distance_to_goal": 0.5,
            "success": 1.0,
            "spl": 0.75,
            "actions": [1, 1, 2, 0],
        },
    ),
}


def fill(msg: Any, values: dict[str, Any]) -> Any:
    for name, value in values.items():
        setattr(msg, name, fill(getattr(msg, name), value) if isinstance(value, dict) else value)
    return msg


def assert_subset(actual: Any, expected: Any, path: str = "") -> None:
    """Every expected field is in ``actual`` with the same value (NaN equals NaN)."""
    if isinstance(expected, dict):
        assert isinstance(actual, dict), f"{path}: {actual!r}"
        for key, value in expected.items():
            assert key in actual, f"{path}.{key} missing"
            assert_subset(actual[key], value, f"{path}.{key}")
    elif isinstance(expected, list):
        assert isinstance(actual, list) and len(actual) == len(expected), f"{path}: {actual!r}"
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            assert_subset(a, e, f"{path}[{i}]")
    elif isinstance(expected, float) and math.isnan(expected):
        assert isinstance(actual, float) and math.isnan(actual), f"{path}: {actual!r}"
    else:
        assert actual == expected and type(actual) is type(expected), f"{path}: {actual!r} != {expected!r}"


class Peer(SpunPeer):
    """The graph the commands look at: an rclpy node spun on a background thread."""

    def __init__(self) -> None:
        super().__init__()
        self.node = Node(PEER, context=self.context)
        self.node.declare_parameter("gain", 1)
        self.node.declare_parameter("label", "x")
        self.node.declare_parameter("sim.max_steps", 500)
        self.node.declare_parameter("weights", [0.5, 1.5])
        self.lock = threading.Lock()
        self.received: dict[str, list[Any]] = {"pub": [], "pub_many": [], "gain": []}
        self.samples = {
            name: self.node.create_publisher(cls, f"/cli_test/{name}", RELIABLE) for name, (cls, _) in SAMPLES.items()
        }
        self.gain_pub = self.node.create_publisher(Int64, "/cli_test/gain", RELIABLE)
        self.hz_pub = self.node.create_publisher(Int64, "/cli_test/hz", RELIABLE)
        latched = self.node.create_publisher(AcousticGrid, "/cli_test/latched_grid", LATCHED)
        latched.publish(fill(AcousticGrid(), SAMPLES["acoustic_grid"][1]))
        self.node.create_subscription(Waypoint, "/cli_test/pub", lambda m: self._got("pub", m), RELIABLE)
        self.node.create_subscription(
            DiscreteAction, "/cli_test/pub_many", lambda m: self._got("pub_many", m), RELIABLE
        )
        self.node.create_subscription(Int64, "/cli_test/gain", lambda m: self._got("gain", m.data), RELIABLE)
        self.node.create_timer(0.2, self._publish_samples)
        self.node.create_timer(0.1, self._publish_gain)
        self.spin(self.node, also=(self._hz,))

    def _got(self, key: str, value: Any) -> None:
        with self.lock:
            self.received[key].append(value)

    def got(self, key: str) -> list[Any]:
        with self.lock:
            return list(self.received[key])

    def _publish_samples(self) -> None:
        for name, (cls, values) in SAMPLES.items():
            self.samples[name].publish(fill(cls(), values))

    def _publish_gain(self) -> None:
        # Read at run time, so `ros2 param set` changes what the node does.
        self.gain_pub.publish(Int64(data=self.node.get_parameter("gain").value))

    def _hz(self) -> None:
        """Exactly HZ on average: an absolute schedule that catches up when the thread is late."""
        k, start = 0, time.monotonic()
        while not self.stop.wait(max(0.0, start + k / HZ - time.monotonic())):
            self.hz_pub.publish(Int64(data=k))
            k += 1


# The list and info verbs start the `ros2` daemon (in a runtime directory of this file's own); it
# is stopped when the file's tests are done.
daemon_stopped_at_the_end = daemon_fixture()
peer = peer_fixture(Peer)


def ros2_all(commands: list[list[str]], timeout: float = 90) -> list[subprocess.CompletedProcess]:
    """``rosgraph.ros2_all``: the commands run concurrently, at most ``timeout`` s in all."""
    return run_concurrently(commands, timeout)


def yaml_document(result: subprocess.CompletedProcess) -> Any:
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.endswith("---\n"), result.stdout
    return yaml.safe_load(result.stdout[: -len("---\n")])


def test_qos_choices_are_rclpys_short_keys():
    # The parser lists them without importing rclpy (which would slow every `ros2` call down).
    from rclpy import qos

    from avgen_ros2cli.api import options

    assert qos.QoSPresetProfiles.short_keys() == options.QOS_PROFILES
    assert qos.QoSReliabilityPolicy.short_keys() == options.QOS_RELIABILITY
    assert qos.QoSDurabilityPolicy.short_keys() == options.QOS_DURABILITY
    assert qos.QoSHistoryPolicy.short_keys() == options.QOS_HISTORY
    assert qos.QoSLivelinessPolicy.short_keys() == options.QOS_LIVELINESS


# -- topic ------------------------------------------------------------------------------------


def test_echo_once_prints_each_avgen_type_as_yaml(peer: Peer):
    names = list(SAMPLES)
    results = ros2_all([["topic", "echo", "--once", "--spin-time", SPIN, f"/cli_test/{n}"] for n in names])
    for name, result in zip(names, results, strict=True):
        assert_subset(yaml_document(result), SAMPLES[name][1], name)


def test_echo_options(peer: Peer):
    results = ros2_all(
        [
            # transient local publisher: echo must pick its QoS to get the message sent before it started
            ["topic", "echo", "--once", "--spin-time", SPIN, "/cli_test/latched_grid"],
            ["topic", "echo", "--once", "--spin-time", SPIN, "/cli_test/latched_grid", "--field", "info.width"],
            ["topic", "echo", "--once", "--spin-time", SPIN, "/cli_test/binaural_audio", "--no-arr", "--no-str"],
            ["topic", "echo", "--once", "--spin-time", SPIN, "/cli_test/binaural_audio", "-l", "2"],
            ["topic", "echo", "--once", "--spin-time", SPIN, "/cli_test/discrete_action", "--csv"],
            ["topic", "echo", "--once", "/cli_test/discrete_action", "avgen_msgs/msg/DiscreteAction"],
        ]
    )
    latched, field, no_arr, truncated, csv, typed = results
    assert_subset(yaml_document(latched), SAMPLES["acoustic_grid"][1])
    assert field.stdout == "3\n---\n", field.stdout + field.stderr
    doc = yaml_document(no_arr)
    assert doc["data"] == "<sequence type: float, length: 8>"
    assert doc["header"]["frame_id"] == "<string length: <9>>"
    assert yaml_document(truncated)["data"] == [0.5, -0.25, "..."]
    assert csv.returncode == 0 and csv.stdout == "12,0,base_link,2\n", csv.stdout + csv.stderr
    assert yaml_document(typed)["action"] == 2


def test_hz_reports_the_publishing_rate(peer: Peer):
    hz = Streaming("topic", "hz", "--spin-time", SPIN, "/cli_test/hz")
    try:
        lines = hz.wait_for(lambda ls: sum(x.startswith("average rate:") for x in ls) >= 3, 45)
    finally:
        hz.interrupt()
    rates = [float(x.split(":")[1]) for x in lines if x.startswith("average rate:")]
    assert len(rates) >= 3, lines
    assert abs(rates[-1] - HZ) <= 0.15 * HZ, lines  # a scheduling stall on a busy 2-core machine moves it a little
    stats = lines[lines.index(next(x for x in lines if x.startswith("average rate:"))) + 1]
    assert stats.startswith("\tmin: ") and " max: " in stats and " std dev: " in stats and " window: " in stats


def test_bw_reports_bandwidth(peer: Peer):
    bw = Streaming("topic", "bw", "--spin-time", SPIN, "/cli_test/hz")
    try:
        lines = bw.wait_for(lambda ls: any(x.startswith("\tMessage size mean: ") for x in ls), 30)
    finally:
        bw.interrupt()
    assert "Subscribed to [/cli_test/hz]" in lines, lines
    at = next(i for i, x in enumerate(lines) if " messages" in x)
    assert " B/s from " in lines[at], lines  # an Int64 at 20 Hz is a few hundred bytes per second
    assert lines[at + 1].startswith("\tMessage size mean: ") and lines[at + 1].endswith(" B"), lines


def test_topic_list_and_info(peer: Peer):
    listing, count, info, verbose = ros2_all(
        [
            ["topic", "list", "-t", "--spin-time", LIST_SPIN],
            ["topic", "list", "-c", "--spin-time", LIST_SPIN],
            ["topic", "info", "--spin-time", SPIN, "/cli_test/discrete_action"],
            ["topic", "info", "-v", "--spin-time", SPIN, "/cli_test/latched_grid"],
        ]
    )
    lines = listing.stdout.splitlines()
    assert "/cli_test/discrete_action [avgen_msgs/msg/DiscreteAction]" in lines, listing.stdout
    assert "/cli_test/hz [std_msgs/msg/Int64]" in lines
    assert lines == sorted(lines)
    assert int(count.stdout) >= len(SAMPLES) + 3
    assert info.stdout.splitlines()[:2] == ["Type: avgen_msgs/msg/DiscreteAction", "Publisher count: 1"]
    assert info.stdout.splitlines()[2].startswith("Subscription count: ")
    text = verbose.stdout
    assert text.startswith("Type: avgen_msgs/msg/AcousticGrid\n\nPublisher count: 1\n\nNode name: avgen_cli_peer\n")
    for line in (
        "Node namespace: /",
        "Endpoint type: PUBLISHER",
        "  Reliability: RELIABLE",
        "  Durability: TRANSIENT_LOCAL",
    ):
        assert f"\n{line}\n" in text, text
    assert "\nGID: " in text and "\nQoS profile:\n" in text and "\nSubscription count: " in text


def test_pub_once_and_times(peer: Peer):
    once, times = ros2_all(
        [
            [
                "topic",
                "pub",
                "--once",
                "/cli_test/pub",
                "avgen_msgs/msg/Waypoint",
                "{index: 7, header: auto, target: {x: 1.5}}",
            ],
            [
                "topic",
                "pub",
                "-t",
                "3",
                "-r",
                "20",
                "/cli_test/pub_many",
                "avgen_msgs/msg/DiscreteAction",
                "{action: 3}",
            ],
        ]
    )
    assert once.returncode == 0, once.stdout + once.stderr
    assert "publisher: beginning loop\n" in once.stdout
    assert "publishing #1: avgen_msgs.msg.Waypoint(" in once.stdout
    assert times.returncode == 0, times.stdout + times.stderr
    assert peer.wait_for(lambda: len(peer.got("pub")) >= 1 and len(peer.got("pub_many")) >= 3, 10)
    msg = peer.got("pub")[0]
    assert msg.index == 7 and msg.target.x == 1.5 and msg.header.stamp.sec > 0  # `header: auto` stamps it
    assert [m.action for m in peer.got("pub_many")] == [3, 3, 3]


# -- node -------------------------------------------------------------------------------------


def test_node_list_and_info(peer: Peer):
    listing, everything, info = ros2_all(
        [
            ["node", "list", "--spin-time", LIST_SPIN],
            ["node", "list", "-a", "--spin-time", LIST_SPIN],
            ["node", "info", "--spin-time", SPIN, f"/{PEER}"],
        ]
    )
    assert f"/{PEER}" in listing.stdout.splitlines()
    assert not any(n.startswith("/_ros2cli") for n in listing.stdout.splitlines())  # the command's own node is hidden
    assert any(n.startswith("/_ros2cli_") for n in everything.stdout.splitlines())
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    sections = [
        "  Subscribers:",
        "  Publishers:",
        "  Service Servers:",
        "  Service Clients:",
        "  Action Servers:",
        "  Action Clients:",
    ]
    assert lines[0] == f"/{PEER}"
    at = [lines.index(s) for s in sections]
    assert at == sorted(at)

    def section(i: int) -> list[str]:
        return lines[at[i] + 1 : at[i + 1] if i + 1 < len(at) else None]

    assert "    /cli_test/pub: avgen_msgs/msg/Waypoint" in section(0)
    assert "    /cli_test/gain: std_msgs/msg/Int64" in section(1)
    assert f"    /{PEER}/get_parameters: rcl_interfaces/srv/GetParameters" in section(2)
    assert section(3) == [""] and section(4) == [""]  # empty sections print one empty line, as ros2cli


# -- param ------------------------------------------------------------------------------------


def test_param_set_changes_what_the_node_does(peer: Peer):
    before = ros2("param", "get", "--spin-time", SPIN, f"/{PEER}", "gain")
    assert before.stdout == "Integer value is: 1\n", before.stdout + before.stderr
    result = ros2("param", "set", "--spin-time", SPIN, f"/{PEER}", "gain", "5")
    assert result.returncode == 0 and result.stdout == "Set parameter successful\n", result.stdout + result.stderr
    # The node reads the parameter for every message it publishes.
    assert peer.wait_for(lambda: peer.got("gain")[-1:] == [5], 10), peer.got("gain")[-5:]
    assert ros2("param", "get", "--spin-time", SPIN, f"/{PEER}", "gain", "--hide-type").stdout == "5\n"
    wrong = ros2("param", "set", "--spin-time", SPIN, f"/{PEER}", "gain", "not a number")
    assert wrong.returncode == 1
    assert wrong.stderr.startswith("Setting parameter failed: Wrong parameter type"), wrong.stderr
    assert peer.node.get_parameter("gain").value == 5


def test_param_list_get_and_dump(peer: Peer):
    one, every, label, weights, dump = ros2_all(
        [
            ["param", "list", "--spin-time", SPIN, f"/{PEER}"],
            ["param", "list", "--spin-time", LIST_SPIN],
            ["param", "get", "--spin-time", SPIN, f"/{PEER}", "label"],
            ["param", "get", "--spin-time", SPIN, f"/{PEER}", "weights"],
            ["param", "dump", "--spin-time", SPIN, f"/{PEER}"],
        ]
    )
    names = one.stdout.splitlines()
    assert names == sorted(names) and {"  gain", "  label", "  sim.max_steps", "  use_sim_time"} <= set(names), (
        one.stdout
    )
    assert f"/{PEER}:" in every.stdout.splitlines(), every.stdout + every.stderr
    assert label.stdout == "String value is: x\n"
    assert weights.stdout.startswith("Double values are: "), weights.stdout
    params = yaml.safe_load(dump.stdout)[f"/{PEER}"]["ros__parameters"]
    assert params["label"] == "x" and params["sim"] == {"max_steps": 500} and params["weights"] == [0.5, 1.5]
    assert params["use_sim_time"] is False


def test_param_set_changes_what_planner_node_does(tmp_path: Path):
    """`ros2 param set` on planner_node: the next decision request's navigability mask is the one
    the planner core computes with the new value; a value the config refuses, and a parameter read
    at start-up only, are refused with the reason, and nothing changes."""
    library = SceneLibrary()
    res = resolve(load_split("val_unheard")[20], library)
    x, y = res.entry.graph.positions[res.start_node]
    occupancy = OccupancyMap()
    occupancy.update(res.entry.depth.render(x, y, HEADING_YAW[res.episode.start_heading]), np.zeros(3))
    values, resolution, origin = occupancy.to_grid_values(), occupancy.resolution, occupancy.origin
    as_sent = convert.occupancy_to_msg(values, resolution, origin, convert.stamp(0.0))
    seen = OccupancyMap.from_grid_values(  # the map as the node gets it (float32 resolution)
        convert.msg_to_occupancy(as_sent), as_sent.info.resolution, origin
    )
    wider = PlannerConfig(agent_radius=0.45)

    def core_mask(config: PlannerConfig) -> list[bool]:
        mask = navigable_mask(seen, (0.0, 0.0, 0.0), config)
        mask[STOP_INDEX] = True  # as DecisionLoop sends it
        return [bool(v) for v in mask]

    assert core_mask(PlannerConfig()) != core_mask(wider), "the new value must make a visible difference"
    planner = NodeProcess(
        "avgen_planner",
        "planner_node",
        "-p",
        "use_sim_time:=false",
        "-p",
        "decision.retry_after:=60.0",
        log_dir=tmp_path,
    )
    probe = Probe("param_driver")
    n = probe.node
    requests: list[DecisionRequest] = []
    n.create_subscription(DecisionRequest, "/avgen/decision_request", requests.append, qos.COMMAND)
    map_pub = n.create_publisher(OccupancyGrid, "/avgen/occupancy", qos.MAP)
    odom_pub = n.create_publisher(Odometry, "/odom", RELIABLE)

    def step(t: float) -> None:
        """Map and pose of stamp t, again until the planner's decision request for t arrives."""
        for _attempt in range(30):  # a repeated step gets the pending request again
            map_pub.publish(convert.occupancy_to_msg(values, resolution, origin, convert.stamp(t)))
            odom_pub.publish(convert.pose_to_odom(np.zeros(3), convert.stamp(t)))
            if probe.spin_until(lambda: any(convert.seconds(r.header.stamp) == t for r in requests), 1.0):
                return
        raise AssertionError(f"no decision request at t={t}\n{planner.log()}")

    def param(*args: str) -> subprocess.CompletedProcess:
        return ros2("param", *args[:1], "--spin-time", SPIN, "/planner_node", *args[1:])

    try:
        probe.wait_for_subscribers(map_pub)
        probe.wait_for_subscribers(odom_pub)
        step(0.0)
        assert list(requests[-1].navigable) == core_mask(PlannerConfig())
        done = param("set", "planner.agent_radius", "0.45")
        assert done.returncode == 0 and done.stdout == "Set parameter successful\n", done.stdout + done.stderr
        assert param("get", "planner.agent_radius").stdout == "Double value is: 0.45\n"
        step(1.0)  # a new step while the request is unanswered: asked again, with a fresh mask
        assert list(requests[-1].navigable) == core_mask(wider), planner.log()

        bad = param("set", "planner.max_actions", "0")
        assert bad.returncode == 1
        assert bad.stderr == "Setting parameter failed: planner: max_actions must be at least 1, got 0\n", bad.stderr
        fixed = param("set", "sync.tolerance", "0.5")
        assert fixed.returncode == 1
        assert fixed.stderr.startswith("Setting parameter failed: sync.tolerance is read at start-up only"), (
            fixed.stderr
        )
        after = ros2_all(
            [
                ["param", "get", "--spin-time", SPIN, "/planner_node", name]
                for name in ("planner.max_actions", "sync.tolerance")
            ]
        )
        assert [r.stdout for r in after] == ["Integer value is: 10\n", "Double value is: 0.02\n"], (
            [r.stderr for r in after],
            planner.log(),
        )
        assert planner.alive(), planner.log()
    finally:
        probe.close()
        planner.stop()


# -- bad input ----------------------------------------------------------------------------------

BAD_INPUT = [
    (
        ["topic", "echo", "--spin-time", "1", "/cli_test/nothing_here"],
        "Could not determine the type for the passed topic",
    ),
    (["topic", "echo", "/cli_test/x", "avgen_msgs/msg/NoSuchType"], "The passed message type is invalid"),
    (["topic", "info", "--spin-time", "1", "/cli_test/nothing_here"], "Unknown topic '/cli_test/nothing_here'"),
    (["topic", "pub", "/cli_test/x", "avgen_msgs/msg/NoSuchType", "{}"], "The passed message type is invalid"),
    (["topic", "pub", "/cli_test/x", "no_such_pkg/msg/Foo", "{}"], "The passed message type is invalid"),
    (
        ["topic", "pub", "/cli_test/x", "avgen_msgs/msg/DiscreteAction", "{action: [1"],
        "The passed value is not valid YAML: ",
    ),
    (
        ["topic", "pub", "/cli_test/x", "avgen_msgs/msg/DiscreteAction", "plain text"],
        "The passed value needs to be a dictionary in YAML format",
    ),
    (
        ["topic", "pub", "/cli_test/x", "avgen_msgs/msg/DiscreteAction", "{no_such_field: 1}"],
        "Failed to populate field: ",
    ),
    (["topic", "pub", "/cli_test/x", "avgen_msgs/msg/DiscreteAction", "{action: 300}"], "Failed to populate field: "),
    (
        ["topic", "pub", "/cli_test/x", "avgen_msgs/msg/DecisionRequest", "{navigable: [true]}"],
        "Failed to populate field: ",
    ),
    (["node", "info", "--spin-time", "1", "/no_such_node"], "Unable to find node '/no_such_node'"),
    (["param", "get", "--spin-time", "1", "/no_such_node", "x"], "Node not found"),
    (["param", "get", "--spin-time", SPIN, f"/{PEER}", "no_such_param"], "Parameter not set"),
]


def test_bad_input_is_one_clear_line_and_exit_1(peer: Peer):
    results = ros2_all([cmd for cmd, _ in BAD_INPUT])
    problems = []
    for (cmd, message), result in zip(BAD_INPUT, results, strict=True):
        err = result.stderr.strip()
        if result.returncode != 1 or not err.startswith(message) or len(err.splitlines()) != 1 or "Traceback" in err:
            problems.append(f"ros2 {' '.join(cmd)}: rc={result.returncode} stderr={result.stderr!r}")
    assert not problems, "\n".join(problems)
