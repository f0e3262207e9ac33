"""`ros2 bag record / info / play / reindex` on the running graph, checked with an independent reader.

A live run: sim_node on a benchmark episode, occupancy_node and acoustic_node, a probe that
subscribes to the same topics (raw) and acts in lock-step, and `ros2 bag record` alongside. Then:
rosbags reads the bag directly and every message equals what the probe received (bytes and
deserialised values); `ros2 bag info` counts match; `ros2 bag play` into fresh perception nodes
reproduces the live run's final grids; a SIGKILLed recorder leaves a readable bag (killed mid-write
in a stream of sensor data: info and replay's reader give every message up to the last flushed
chunk, reindex repairs it; ten times under ``make test-faults``); bad input is one clear error
line and a non-zero exit.
"""

from __future__ import annotations

import itertools
import json
import os
import random
import re
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph import LoggedProcess, NodeProcess, Probe
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_msgs.msg import String

from avgen_msgs.msg import AcousticGrid, BinauralAudio, DiscreteAction, EpisodeStatus
from avgen_msgs.srv import ResetEpisode
from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config
from avgen_ros import convert, qos
from avgen_ros2cli.api import bags

pytestmark = pytest.mark.dds
ROOT = Path(__file__).resolve().parents[1]
ROS2 = ROOT / "tools" / "bin" / "ros2"
ACTIONS = [1, 1, 2, 1, 1, 3, 1, 1, 2, 1]  # MOVE_FORWARD / TURN_LEFT / TURN_RIGHT, no STOP: ends at max_steps
SENSORS = ["/avgen/audio", "/camera/depth/image_raw", "/odom", "/clock"]
TOPICS = {
    "/avgen/audio": (BinauralAudio, "avgen_msgs/msg/BinauralAudio"),
    "/camera/depth/image_raw": (Image, "sensor_msgs/msg/Image"),
    "/odom": (Odometry, "nav_msgs/msg/Odometry"),
    "/clock": (Clock, "rosgraph_msgs/msg/Clock"),
    "/avgen/episode": (EpisodeStatus, "avgen_msgs/msg/EpisodeStatus"),
    "/avgen/occupancy": (OccupancyGrid, "nav_msgs/msg/OccupancyGrid"),
    "/avgen/acoustic_map": (AcousticGrid, "avgen_msgs/msg/AcousticGrid"),
}
DEEP_BEST_EFFORT = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
DEEP_RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
DEEP_LATCHED = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
SENSOR_TYPES = {"audio": BinauralAudio, "depth": Image, "odom": Odometry}
PROBE_QOS = {"/avgen/episode": DEEP_RELIABLE, "/avgen/occupancy": DEEP_LATCHED, "/avgen/acoustic_map": DEEP_LATCHED}


def ros2(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROS2), *args], capture_output=True, text=True, timeout=timeout)


def stamp_of(topic: str, msg) -> float:
    return convert.seconds(msg.clock if topic == "/clock" else msg.header.stamp)


def wait_for(condition, timeout: float, what: str, step: float = 0.05) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(step)
    assert condition(), f"timed out after {timeout:.0f} s waiting for {what}"


class Recorder(LoggedProcess):
    """`ros2 bag record` as a process; its log tells when it has subscribed."""

    def __init__(self, *args: str, log: Path) -> None:
        super().__init__([str(ROS2), "bag", "record", *args], log)

    def wait_subscribed(self, topics, timeout: float = 60.0) -> None:
        wait_for(
            lambda: all(f"Subscribed to topic '{t}'" in self.log() for t in topics) or self.proc.poll() is not None,
            timeout,
            f"the recorder to subscribe to {topics}",
        )
        assert self.proc.poll() is None, self.log()

    def stop(self, timeout: float = 30.0, sig: int = signal.SIGINT) -> int:
        return super().stop(timeout, sig)


@dataclass
class LiveRun:
    bag: Path
    received: dict[str, list[bytes]] = field(default_factory=dict)  # topic -> raw CDR, in order
    hashes: dict[str, str] = field(default_factory=dict)  # topic -> the publisher's advertised type hash
    last_stamp: float = 0.0
    grid: OccupancyGrid | None = None
    acoustic: AcousticGrid | None = None


@pytest.fixture(scope="module")
def live(tmp_path_factory) -> LiveRun:
    """One lock-step episode of sim_node (10 actions) with the perception nodes and the recorder."""
    tmp = tmp_path_factory.mktemp("live")
    run = LiveRun(tmp / "bag")
    occ = NodeProcess("avgen_perception", "occupancy_node", log_dir=tmp)
    aco = NodeProcess("avgen_perception", "acoustic_node", log_dir=tmp)
    # A sample that DDS drops (best effort, a reader matched late, a full queue on a loaded machine) is
    # published again after republish_after, as in the stack; the nodes and replay skip the repeats.
    sim = NodeProcess(
        "avgen_sim", "sim_node", "-p", "republish_after:=3.0", "-p", f"sim.max_steps:={len(ACTIONS)}", log_dir=tmp
    )
    probe = Probe("bag_probe")
    recorder = None
    try:
        n = probe.node
        raw: dict[str, list[bytes]] = {t: [] for t in TOPICS}
        stamps: dict[str, set[float]] = {t: set() for t in TOPICS}
        last: dict[str, object] = {}

        def keep(topic: str, cls):
            def on(data: bytes) -> None:
                raw[topic].append(data)
                msg = deserialize_message(data, cls)
                stamps[topic].add(stamp_of(topic, msg))
                last[topic] = msg

            return on

        subs = {
            topic: n.create_subscription(cls, topic, keep(topic, cls), PROBE_QOS.get(topic, DEEP_BEST_EFFORT), raw=True)
            for topic, (cls, _) in TOPICS.items()
        }
        action_pub = n.create_publisher(DiscreteAction, "/avgen/action", qos.COMMAND)
        client = n.create_client(ResetEpisode, "/avgen/reset_episode")
        assert probe.spin_until(client.service_is_ready, 90.0), sim.log()
        for topic in ("/avgen/occupancy", "/avgen/acoustic_map"):
            probe.wait_for_publishers(topic, timeout=60.0)
        recorder = Recorder("-o", str(run.bag), *TOPICS, "--flush-interval", "0.2", log=tmp / "recorder.log")
        recorder.wait_subscribed(TOPICS)
        for topic in TOPICS:  # the recorder is matched with every publisher before the episode starts
            assert probe.spin_until(
                lambda t=topic: any(i.node_name == "rosbag2_recorder" for i in n.get_subscriptions_info_by_topic(t)),
                30.0,
            ), topic
        probe.wait_for_subscribers(action_pub)
        for topic, sub in subs.items():  # the probe's own readers are matched too, so step 0 reaches it
            assert probe.spin_until(lambda s=sub: s.get_publisher_count() > 0, 30.0), topic
        run.hashes = {t: str(n.get_publishers_info_by_topic(t)[0].topic_type_hash) for t in TOPICS}

        future = client.call_async(ResetEpisode.Request(mode=0, split="test_unheard", index=0))
        assert probe.spin_until(future.done, 60.0) and future.result().success, future.result()
        for k in range(len(ACTIONS) + 1):
            t = float(k)

            def step_done(t: float = t) -> bool:
                return all(t in stamps[topic] for topic in TOPICS)

            assert probe.spin_until(step_done, 60.0), (k, {x: sorted(s)[-3:] for x, s in stamps.items()}, sim.log())
            if k < len(ACTIONS):
                msg = DiscreteAction(action=ACTIONS[k])
                msg.header.stamp, msg.header.frame_id = convert.stamp(t), "base_link"
                action_pub.publish(msg)
        assert last["/avgen/episode"].state != 0, "the episode should have ended at max_steps"
        explored = [np.asarray(deserialize_message(d, OccupancyGrid).data) >= 0 for d in raw["/avgen/occupancy"]]
        # One episode: the map only grows (a late /avgen/episode must not wipe its first steps).
        assert all((a <= b).all() for a, b in itertools.pairwise(explored)), [int(e.sum()) for e in explored]
        run.last_stamp = float(len(ACTIONS))
        run.grid, run.acoustic = last["/avgen/occupancy"], last["/avgen/acoustic_map"]
        assert stamp_of("/avgen/occupancy", run.grid) == run.last_stamp
        assert recorder.stop() == 0, recorder.log()
        run.received = raw
        assert "Traceback" not in recorder.log(), recorder.log()
    finally:
        if recorder is not None:
            recorder.stop()
        probe.close()
        for node in (sim, occ, aco):
            node.stop()
    return run


def rosbags_messages(bag: Path) -> tuple[dict[str, list[bytes]], dict[str, list[object]]]:
    """Every message of the bag through rosbags alone (types from the bag's own definitions)."""
    store = get_typestore(Stores.EMPTY)
    raw: dict[str, list[bytes]] = {}
    decoded: dict[str, list[object]] = {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            assert conn.msgdef.data, f"{conn.topic}: the bag carries no message definition"
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, _t, data in reader.messages():
            raw.setdefault(conn.topic, []).append(bytes(data))
            decoded.setdefault(conn.topic, []).append(store.deserialize_cdr(data, conn.msgtype))
    return raw, decoded


def same(ros_msg, other, where: str = "msg") -> None:
    """An rclpy message and a rosbags message hold the same values, field by field."""
    for name in ros_msg.get_fields_and_field_types():
        a, b = getattr(ros_msg, name), getattr(other, name)
        if hasattr(a, "get_fields_and_field_types"):
            same(a, b, f"{where}.{name}")
        elif isinstance(a, str | bool | int | float):
            assert a == b or (isinstance(a, float) and np.isnan(a) and np.isnan(b)), f"{where}.{name}: {a!r} != {b!r}"
        else:
            assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=np.asarray(a).dtype.kind == "f"), (
                f"{where}.{name} differs"
            )


def test_rosbags_reads_back_every_message_the_probe_received(live: LiveRun) -> None:
    raw, decoded = rosbags_messages(live.bag)
    for topic, (cls, _) in TOPICS.items():
        assert raw.get(topic) == live.received[topic], f"{topic}: bag and live bytes differ"
        for data, msg in zip(live.received[topic], decoded[topic], strict=True):
            same(deserialize_message(data, cls), msg, topic)
    # One audio block per step; a step the simulator published again is byte-identical to the first.
    blocks = {}
    for data in live.received["/avgen/audio"]:
        blocks.setdefault(stamp_of("/avgen/audio", deserialize_message(data, BinauralAudio)), set()).add(data)
    assert sorted(blocks) == [float(k) for k in range(len(ACTIONS) + 1)]
    assert all(len(copies) == 1 for copies in blocks.values())


def test_metadata_is_rosbag2_version_9_with_offered_qos_and_type_hashes(live: LiveRun) -> None:
    meta = yaml.safe_load((live.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["ros_distro"] == "jazzy"
    assert meta["relative_file_paths"] == [f"{live.bag.name}.mcap"]
    topics = {e["topic_metadata"]["name"]: e for e in meta["topics_with_message_count"]}
    assert set(topics) == set(TOPICS)
    for name, (_, type_name) in TOPICS.items():
        tm = topics[name]["topic_metadata"]
        assert tm["type"] == type_name and tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == live.hashes[name]
        assert topics[name]["message_count"] == len(live.received[name])
    audio_qos = topics["/avgen/audio"]["topic_metadata"]["offered_qos_profiles"][0]
    map_qos = topics["/avgen/occupancy"]["topic_metadata"]["offered_qos_profiles"][0]
    assert (audio_qos["reliability"], audio_qos["durability"]) == ("best_effort", "volatile")
    assert (map_qos["reliability"], map_qos["durability"]) == ("reliable", "transient_local")
    assert meta["message_count"] == sum(len(v) for v in live.received.values())
    # The hashes rosbags computes from the definitions in the bag are the publishers' too.
    with Reader(live.bag) as reader:
        for conn in reader.connections:
            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            assert store.hash_rihs01(conn.msgtype) == live.hashes[conn.topic], conn.topic
            assert conn.ext.offered_qos_profiles, conn.topic


def test_info_prints_rosbag2s_layout_and_the_counts(live: LiveRun) -> None:
    r = ros2("bag", "info", str(live.bag))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == ""
    assert lines[1] == f"Files:             {live.bag.name}.mcap"
    assert re.fullmatch(r"Bag size:          \d+\.\d (KiB|MiB)", lines[2])
    assert lines[3:5] == ["Storage id:        mcap", "ROS Distro:        jazzy"]
    assert re.fullmatch(r"Duration:          \d+\.\d{9}s", lines[5])
    assert re.fullmatch(r"Start:             \w{3} [ \d]\d \d{4} \d\d:\d\d:\d\d\.\d{9} \(\d+\.\d{9}\)", lines[6])
    assert lines[7].startswith("End:               ")
    total = sum(len(v) for v in live.received.values())
    assert lines[8] == f"Messages:          {total}"
    assert lines[9].startswith("Topic information: Topic: ")
    counts = dict(re.findall(r"Topic: (\S+) \| Type: \S+ \| Count: (\d+) \| Serialization Format: cdr", r.stdout))
    assert {t: int(c) for t, c in counts.items()} == {t: len(v) for t, v in live.received.items()}
    assert lines[-2:] == ["Service:           0", "Service information: "]
    names = ros2("bag", "info", str(live.bag), "-t")
    assert names.stdout.split() == sorted(TOPICS)


PLAY_OPTIONS = ("--wait-for-subscribers", "30", "--rate", "0.25")


def test_play_into_fresh_perception_nodes_reproduces_the_live_grids(live: LiveRun, tmp_path: Path) -> None:
    occ = NodeProcess("avgen_perception", "occupancy_node", log_dir=tmp_path)
    aco = NodeProcess("avgen_perception", "acoustic_node", log_dir=tmp_path)
    probe = Probe("play_probe")
    grids: dict[float, OccupancyGrid] = {}
    acoustic: dict[float, AcousticGrid] = {}
    try:
        n = probe.node
        n.create_subscription(
            OccupancyGrid, "/avgen/occupancy", lambda m: grids.__setitem__(stamp_of("", m), m), DEEP_LATCHED
        )
        n.create_subscription(
            AcousticGrid, "/avgen/acoustic_map", lambda m: acoustic.__setitem__(stamp_of("", m), m), DEEP_LATCHED
        )
        for topic in ("/avgen/occupancy", "/avgen/acoustic_map"):
            probe.wait_for_publishers(topic, timeout=60.0)
        for topic, count in (("/avgen/audio", 1), ("/camera/depth/image_raw", 1), ("/odom", 2)):
            assert probe.spin_until(lambda t=topic, c=count: n.count_subscribers(t) >= c, 60.0), topic
        play = subprocess.Popen(
            # a quarter of the recorded rate: best-effort samples (KEEP_LAST 5) that arrive while a fresh
            # node is still busy with its first ones are dropped, and this test needs every step (clean-clone
            # runs lost stamps 0-4 and 6 at full rate, and 1, 2 and 4 at half)
            [str(ROS2), "bag", "play", str(live.bag), "--topics", *SENSORS, *PLAY_OPTIONS],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        while play.poll() is None:
            probe.spin_until(lambda: False, 0.1)
        out = play.stdout.read()
        assert play.returncode == 0, out
        assert "Traceback" not in out
        got = probe.spin_until(lambda: live.last_stamp in grids and live.last_stamp in acoustic, 30.0)
        assert got, f"{out}\ngrids at {sorted(grids)}, acoustic at {sorted(acoustic)}\n{occ.log()}\n{aco.log()}"
    finally:
        probe.close()
        occ.stop()
        aco.stop()
    assert sorted(grids) == [float(k) for k in range(len(ACTIONS) + 1)]
    played, recorded = grids[live.last_stamp], live.grid
    pv, rv = convert.msg_to_occupancy(played), convert.msg_to_occupancy(recorded)
    assert np.array_equal(pv, rv), f"{int((pv != rv).sum())} cells differ"
    assert played.info.resolution == recorded.info.resolution
    a, b = convert.msg_to_acoustic(acoustic[live.last_stamp]), convert.msg_to_acoustic(live.acoustic)
    assert np.array_equal(a, b, equal_nan=True)


def test_replay_of_the_recorded_bag_ends_with_the_live_grids(live: LiveRun, tmp_path: Path) -> None:
    torch.manual_seed(7)
    cfg = load_config("av_wan", "cpu")
    ckpt = checkpoint.save(tmp_path / "av_wan.pt", checkpoint.model_payload(build_policy(cfg), cfg))
    out = tmp_path / "replay"
    r = ros2("run", "avgen_bringup", "replay", str(live.bag), "--checkpoint", str(ckpt), "--out", str(out), "--every=5")
    assert r.returncode == 0, r.stdout + r.stderr
    assert np.array_equal(np.load(out / "occupancy.npy"), convert.msg_to_occupancy(live.grid))
    assert np.array_equal(np.load(out / "acoustic.npy"), convert.msg_to_acoustic(live.acoustic), equal_nan=True)
    lines = [json.loads(x) for x in (out / "waypoints.jsonl").read_text().splitlines()]
    assert [(d["step"], d["stamp"]) for d in lines] == [(0, 0.0), (5, 5.0), (10, 10.0)]
    assert all(0 <= d["index"] <= 80 and d["navigable"][d["index"]] == "1" for d in lines)


# -- crash safety ----------------------------------------------------------------------------------
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_sigkilled_recorder_leaves_a_readable_bag(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "killed"
    probe = Probe("chatter")
    pub = probe.node.create_publisher(String, "/chatter", 10)
    recorder = Recorder("-o", str(bag), "/chatter", "-s", storage, "--flush-interval", "0.1", log=tmp_path / "rec.log")
    try:
        recorder.wait_subscribed(["/chatter"])
        probe.wait_for_subscribers(pub)
        sent = 0

        def flushed() -> int:
            try:
                meta = bags.read_metadata(bag)
            except bags.BagError:
                return 0
            return meta.message_count

        deadline = time.monotonic() + 30
        while flushed() < 20 and time.monotonic() < deadline:
            pub.publish(String(data=f"hello {sent}"))
            sent += 1
            probe.spin_until(lambda: False, 0.02)
        assert flushed() >= 20, recorder.log()
        os.killpg(recorder.proc.pid, signal.SIGKILL)
        recorder.proc.wait(10)
    finally:
        recorder.stop()
        probe.close()
    at_kill = flushed()
    info = ros2("bag", "info", str(bag))
    assert info.returncode == 0, info.stderr
    count = int(re.search(r"Messages:\s+(\d+)", info.stdout).group(1))
    assert at_kill <= count <= sent
    if storage == "mcap":
        assert "was not closed" in info.stderr and "ros2 bag reindex" in info.stderr
    with bags.Bag(bag) as b:
        texts = [deserialize_message(d, String).data for _, _, d in b.messages()]
    assert texts == [f"hello {i}" for i in range(count)]
    r = ros2("bag", "reindex", str(bag))
    assert r.returncode == 0, r.stderr
    with Reader(bag) as reader:  # an independent reader needs the index: now there is one
        assert [deserialize_message(bytes(d), String).data for _, _, d in reader.messages()] == texts
    again = ros2("bag", "info", str(bag))
    assert again.returncode == 0 and "was not closed" not in again.stderr
    assert f"Messages:          {count}" in again.stdout


REPLAY_TOPICS = {"audio": "/avgen/audio", "depth": "/camera/depth/image_raw", "odom": "/odom"}


def kill_recorder_mid_write(tmp_path: Path, rng) -> tuple[int, int]:
    """Three sensor streams (about 4 MB/s) while ``ros2 bag record`` is SIGKILLed at a random moment,
    mid-write. ``ros2 bag info`` and replay's reader (avgen_bringup.replay.read_bag) then give,
    per topic, the first N published messages, where the missing ones were published within the
    last flush interval (plus scheduling slack) before the kill; ``ros2 bag reindex`` gives a bag
    that rosbags reads, with the same messages. Returns (steps published, steps recorded)."""
    from avgen_bringup.replay import read_bag

    bag = tmp_path / "killed"
    probe = Probe("sensors")
    pubs = {k: probe.node.create_publisher(cls, REPLAY_TOPICS[k], DEEP_RELIABLE) for k, cls in SENSOR_TYPES.items()}
    args = ["-o", str(bag), *REPLAY_TOPICS.values(), "--flush-interval", "0.5", "--flush-bytes", str(1 << 20)]
    recorder = Recorder(*args, log=tmp_path / "rec.log")
    audio = np.zeros((2, 16000), dtype=np.float32)
    depth = np.ones((128, 128), dtype=np.float32)
    sent_at: list[float] = []  # monotonic time each step's three messages were published
    try:
        recorder.wait_subscribed(list(REPLAY_TOPICS.values()))
        for pub in pubs.values():
            probe.wait_for_subscribers(pub)
        kill_at = time.monotonic() + rng.uniform(1.5, 3.0)
        while time.monotonic() < kill_at:
            t = convert.stamp(float(len(sent_at)))
            pubs["audio"].publish(convert.audio_to_msg(audio, 16000, t, "base_link"))
            pubs["depth"].publish(convert.depth_to_msg(depth, t, "camera_depth_optical_frame"))
            pubs["odom"].publish(convert.pose_to_odom(np.array([len(sent_at) * 0.01, 0.0, 0.0]), t))
            sent_at.append(time.monotonic())
            probe.spin_until(lambda: False, 0.05)
        os.killpg(recorder.proc.pid, signal.SIGKILL)
        killed = time.monotonic()
        recorder.proc.wait(10)
    finally:
        recorder.stop()
        probe.close()
    sent = len(sent_at)
    info = ros2("bag", "info", str(bag))
    assert info.returncode == 0 and "was not closed" in info.stderr, info.stdout + info.stderr
    counts = {
        k: int(re.search(rf"Topic: {re.escape(t)} \| Type: \S+ \| Count: (\d+)", info.stdout).group(1))
        for k, t in REPLAY_TOPICS.items()
    }
    rec = read_bag(bag, REPLAY_TOPICS)
    stamps = {k: [convert.seconds(m.header.stamp) for m in getattr(rec, k)] for k in REPLAY_TOPICS}
    for k, n in counts.items():
        assert stamps[k] == [float(i) for i in range(n)], k  # the first n, in order, none missing
        assert 0 < n <= sent, (k, n, sent)
        lost_since = killed - sent_at[n] if n < sent else 0.0  # the oldest lost message's age at the kill
        assert lost_since < 0.5 + 1.5, (k, n, sent, lost_since)  # the flush interval, plus slack
    r = ros2("bag", "reindex", str(bag))
    assert r.returncode == 0, r.stderr
    with Reader(bag) as reader:  # an independent reader needs the index: now there is one
        by_topic = {
            t: sum(1 for _ in reader.messages([c for c in reader.connections if c.topic == t]))
            for t in REPLAY_TOPICS.values()
        }
    assert by_topic == {REPLAY_TOPICS[k]: n for k, n in counts.items()}
    again = read_bag(bag, REPLAY_TOPICS)  # through rosbags now
    assert {k: [convert.seconds(m.header.stamp) for m in getattr(again, k)] for k in REPLAY_TOPICS} == stamps
    return sent, min(counts.values())


def recorder_summary(results: list[tuple[int, int]]) -> str:
    lost = [sent - kept for sent, kept in results]
    return (
        f"recorder kills: {len(results)} bags readable: {len(results)} steps published: "
        f"{sum(s for s, _ in results)} recorded: {sum(k for _, k in results)} "
        f"lost (the unflushed chunk): at most {max(lost)} steps per kill"
    )


def test_a_recorder_killed_mid_write_loses_only_its_last_chunk(tmp_path: Path, record_property) -> None:
    record_property(
        "fault summary", "[quick] " + recorder_summary([kill_recorder_mid_write(tmp_path, random.Random())])
    )


@pytest.mark.faults
def test_a_recorder_killed_again_and_again_loses_only_its_last_chunks(tmp_path: Path, record_property) -> None:
    rng = random.Random(int(os.environ.get("AVGEN_FAULT_SEED", "2023")))
    results = []
    for i in range(10):
        (tmp_path / str(i)).mkdir()
        results.append(kill_recorder_mid_write(tmp_path / str(i), rng))
    record_property("fault summary", recorder_summary(results))


def test_a_bag_without_metadata_yaml_is_read_from_its_storage_file(tmp_path: Path) -> None:
    bag = chatter_bag(tmp_path / "nometa", 5)
    (bag / "metadata.yaml").unlink()
    r = ros2("bag", "info", str(bag))
    assert r.returncode == 0 and "Messages:          5" in r.stdout and "metadata.yaml is missing" in r.stderr
    assert ros2("bag", "reindex", str(bag)).returncode == 0
    with Reader(bag) as reader:
        assert reader.message_count == 5


# -- bad input -------------------------------------------------------------------------------------
def chatter_bag(path: Path, n: int = 10) -> Path:
    """A small closed bag of std_msgs/String written in-process."""
    writer = bags.BagWriter(path)
    definition = bags.message_definition("std_msgs/msg/String")
    topic = bags.Topic("/chatter", "std_msgs/msg/String", definition=definition)
    topic.type_hash = bags.type_hash(topic.type, definition)
    handle = writer.add_topic(topic)
    for i in range(n):
        writer.write(handle, 1_000_000_000 + i * 100_000_000, serialize_message(String(data=f"hello {i}")))
    writer.close()
    return path


def assert_clean_error(r: subprocess.CompletedProcess, *needles: str) -> None:
    assert r.returncode != 0, r.stdout
    assert "Traceback" not in r.stderr, r.stderr
    for needle in needles:
        assert needle in r.stderr, r.stderr


def test_missing_bag_is_a_clear_error(tmp_path: Path) -> None:
    for verb in ("info", "play", "reindex"):
        assert_clean_error(ros2("bag", verb, str(tmp_path / "nope")), "does not exist")
    (tmp_path / "empty").mkdir()
    assert_clean_error(ros2("bag", "info", str(tmp_path / "empty")), "not a rosbag2 bag")


def test_truncated_bags_are_clear_errors_or_recovered(tmp_path: Path) -> None:
    bag = chatter_bag(tmp_path / "cut_meta")
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text()[:200])
    assert_clean_error(ros2("bag", "info", str(bag)), "metadata.yaml")

    bag = chatter_bag(tmp_path / "cut_to_nothing")
    (bag / f"{bag.name}.mcap").write_bytes(b"\x89MC")
    assert_clean_error(ros2("bag", "info", str(bag)), "not an MCAP file")
    assert_clean_error(ros2("bag", "play", str(bag)), "not an MCAP file")

    bag = chatter_bag(tmp_path / "cut_in_the_summary")  # data intact, index lost: recovered
    data = (bag / f"{bag.name}.mcap").read_bytes()
    (bag / f"{bag.name}.mcap").write_bytes(data[: len(data) - 100])
    r = ros2("bag", "info", str(bag))
    assert r.returncode == 0 and "Messages:          10" in r.stdout and "was not closed" in r.stderr


def test_unknown_topics_are_clear_errors(tmp_path: Path) -> None:
    bag = chatter_bag(tmp_path / "chatter")
    assert_clean_error(ros2("bag", "play", str(bag), "--topics", "/nope"), "/nope not in bag", "/chatter")
    out = tmp_path / "never"
    r = ros2("bag", "record", "-o", str(out), "/no_such_topic", "--wait-for-topics", "1")
    assert_clean_error(r, "no publisher on /no_such_topic within 1 s")
    with Reader(out) as reader:  # what was recorded (nothing) is still a closed, valid bag
        assert reader.message_count == 0
    assert_clean_error(ros2("bag", "record", "-o", str(tmp_path / "x"), "not a topic!"), "invalid topic name")
    assert_clean_error(ros2("bag", "record", "-o", str(tmp_path / "y")), "at least one topic")
    assert_clean_error(ros2("bag", "record", "-o", str(bag), "/chatter"), "already exists")


def test_a_type_that_is_not_installed_is_a_clear_error_for_play(tmp_path: Path) -> None:
    store = get_typestore(Stores.EMPTY)
    definition = "int32 x\nstring label\n"
    store.register(get_types_from_msg(definition, "foo_msgs/msg/Bar"))
    bag = tmp_path / "foreign"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/bar", "foo_msgs/msg/Bar", typestore=store)
        chatter = writer.add_connection(
            "/chatter",
            "std_msgs/msg/String",
            msgdef=bags.message_definition("std_msgs/msg/String"),
            rihs01=bags.type_hash("std_msgs/msg/String", bags.message_definition("std_msgs/msg/String")),
        )
        msg_type = store.types["foo_msgs/msg/Bar"]
        writer.write(conn, 1_000, bytes(store.serialize_cdr(msg_type(x=3, label="a"), "foo_msgs/msg/Bar")))
        writer.write(chatter, 2_000, serialize_message(String(data="hi")))
    info = ros2("bag", "info", str(bag))
    assert info.returncode == 0 and "Type: foo_msgs/msg/Bar | Count: 1" in info.stdout  # info needs no types
    assert_clean_error(ros2("bag", "play", str(bag)), "/bar", "foo_msgs/msg/Bar", "not installed")
    assert ros2("bag", "play", str(bag), "--topics", "/chatter").returncode == 0


def test_reindex_of_a_closed_bag_rebuilds_the_same_counts(tmp_path: Path) -> None:
    bag = chatter_bag(tmp_path / "ok", 7)
    before = bags.read_metadata(bag)
    shutil.copy(bag / "metadata.yaml", tmp_path / "before.yaml")
    assert ros2("bag", "reindex", str(bag)).returncode == 0
    after = bags.read_metadata(bag)
    assert (after.message_count, after.start_ns, after.duration_ns) == (
        before.message_count,
        before.start_ns,
        before.duration_ns,
    )
    assert [(t.name, t.type, t.count, t.type_hash) for t in after.topics] == [
        (t.name, t.type, t.count, t.type_hash) for t in before.topics
    ]
