"""occupancy_node and acoustic_node over DDS: recorded sensor messages in, the same grids the
cores compute on the same data out; bad input is warned about and dropped, the nodes keep running."""

from __future__ import annotations

import numpy as np
import pytest
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph import NodeProcess, Probe
from sensor_msgs.msg import Image

from avgen_msgs.msg import AcousticGrid, BinauralAudio
from avgen_perception.acoustic_map import AcousticMap
from avgen_perception.occupancy import OccupancyMap
from avgen_ros import convert, qos
from avgen_sim.audio import AudioRenderer
from avgen_sim.env import BatchedNavEnv, EnvConfig
from avgen_sim.episodes import load_split
from avgen_sim.world import SceneLibrary

pytestmark = pytest.mark.dds
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture(scope="module")
def recorded():
    """A short tour of a benchmark episode: (step, depth, odom pose, audio) as the sim produces."""
    ep = load_split("val_unheard")[11]
    env = BatchedNavEnv(
        SceneLibrary(),
        [ep],
        1,
        EnvConfig(observations=("depth", "pose", "audio")),
        audio=AudioRenderer(),
        autoreset=False,
    )
    obs = env.reset()
    out = []
    for k in range(12):
        out.append((k, obs["depth"][0, ..., 0].copy(), obs["pose"][0].astype(np.float64), obs["audio"][0].copy()))
        obs, _, term, _, _ = env.step(env.oracle_actions_now())
        if term[0]:
            break
    return out


class Graph:
    def __init__(self, tmp_path):
        self.occ = NodeProcess("avgen_perception", "occupancy_node", "-p", "use_sim_time:=false", log_dir=tmp_path)
        self.aco = NodeProcess("avgen_perception", "acoustic_node", "-p", "use_sim_time:=false", log_dir=tmp_path)
        self.probe = Probe("feeder")
        n = self.probe.node
        self.depth_pub = n.create_publisher(Image, "/camera/depth/image_raw", RELIABLE)
        self.odom_pub = n.create_publisher(Odometry, "/odom", RELIABLE)
        self.audio_pub = n.create_publisher(BinauralAudio, "/avgen/audio", RELIABLE)
        self.grids: dict[float, OccupancyGrid] = {}
        self.acoustic: dict[float, AcousticGrid] = {}
        n.create_subscription(
            OccupancyGrid,
            "/avgen/occupancy",
            lambda m: self.grids.__setitem__(convert.seconds(m.header.stamp), m),
            qos.MAP,
        )
        n.create_subscription(
            AcousticGrid,
            "/avgen/acoustic_map",
            lambda m: self.acoustic.__setitem__(convert.seconds(m.header.stamp), m),
            qos.MAP,
        )
        self.probe.wait_for_subscribers(self.depth_pub)
        self.probe.wait_for_subscribers(self.audio_pub)
        self.probe.wait_for_subscribers(self.odom_pub, 2)
        self.probe.wait_for_publishers("/avgen/occupancy")
        self.probe.wait_for_publishers("/avgen/acoustic_map")

    def send(self, k: float, depth=None, pose=None, audio=None, depth_msg=None, audio_msg=None) -> None:
        t = convert.stamp(k)
        if pose is not None:
            self.odom_pub.publish(convert.pose_to_odom(pose, t))
        if depth_msg is not None or depth is not None:
            self.depth_pub.publish(depth_msg or convert.depth_to_msg(depth, t, "camera_depth_optical_frame"))
        if audio_msg is not None or audio is not None:
            self.audio_pub.publish(audio_msg or convert.audio_to_msg(audio, 16000, t, "base_link"))

    def close(self) -> None:
        self.probe.close()
        self.occ.stop()
        self.aco.stop()


def test_nodes_produce_the_grids_of_the_cores(recorded, tmp_path):
    graph = Graph(tmp_path)
    try:
        for k, depth, pose, audio in recorded:
            for _attempt in range(3):  # sensor QoS is best effort: resend a step that got lost
                graph.send(k, depth, pose, audio)
                if graph.probe.spin_until(lambda k=k: k in graph.grids and k in graph.acoustic, 5.0):
                    break
            assert k in graph.grids and k in graph.acoustic, f"no grids for step {k}"
    finally:
        graph.close()
    occupancy, acoustic = OccupancyMap(), AcousticMap()
    for _, depth, pose, audio in recorded:
        occupancy.update(depth, pose)
        acoustic.update(audio, pose)
    last = recorded[-1][0]
    grid = graph.grids[last]
    assert grid.header.frame_id == "odom"
    assert np.array_equal(convert.msg_to_occupancy(grid), occupancy.to_grid_values())
    assert (grid.info.resolution, grid.info.origin.position.x) == pytest.approx((0.1, occupancy.origin[0]))
    values = convert.msg_to_acoustic(graph.acoustic[last])
    assert np.array_equal(np.isnan(values), np.isnan(acoustic.values))
    assert np.allclose(np.nan_to_num(values), np.nan_to_num(acoustic.values), rtol=1e-6)
    assert 0 < (convert.msg_to_occupancy(grid) == 100).sum() < (convert.msg_to_occupancy(grid) >= 0).sum()


def test_bad_sensor_input_is_warned_about_and_dropped(recorded, tmp_path):
    graph = Graph(tmp_path)
    try:
        _, depth, pose, audio = recorded[0]
        t = convert.stamp(0.5)
        small = convert.depth_to_msg(depth[:64, :64], t, "camera")
        rgb = convert.depth_to_msg(depth, t, "camera")
        rgb.encoding = "rgb8"
        mono = convert.audio_to_msg(audio[:1], 16000, t, "base_link")
        fast = convert.audio_to_msg(audio, 16000, t, "base_link")
        fast.sample_rate = 48000
        # Send each bad message until its warning shows up (best effort: the first may be lost).
        for depth_msg, audio_msg, occ_text, aco_text in [
            (small, mono, "depth image is 64x64, expected 128x128", "audio has 1 channels, expected 2"),
            (rgb, fast, "depth encoding 'rgb8' is not supported", "audio sample rate is 48000 Hz"),
        ]:

            def warned(occ_text=occ_text, aco_text=aco_text):
                return occ_text in graph.occ.log() and aco_text in graph.aco.log()

            for _attempt in range(25):
                graph.send(0.5, pose=pose, depth_msg=depth_msg, audio_msg=audio_msg)
                if graph.probe.spin_until(warned, 0.2):
                    break
            assert warned()
        holes = depth.copy()
        holes[::3] = np.nan
        holes[1::5] = np.inf
        for _attempt in range(3):
            graph.send(1.0, holes, pose, audio)  # NaN / Inf depth: sanitised, the map still updates
            if graph.probe.spin_until(lambda: 1.0 in graph.grids and 1.0 in graph.acoustic, 5.0):
                break
        assert 1.0 in graph.grids and 1.0 in graph.acoustic
        assert 0.5 not in graph.grids and 0.5 not in graph.acoustic  # the bad ones were dropped
        jumped = pose.copy()
        jumped[0] += 25.0
        for _attempt in range(3):
            graph.send(2.0, depth, jumped, audio)  # an odometry jump: a new map
            if graph.probe.spin_until(lambda: 2.0 in graph.grids, 5.0):
                break
        # The warning is read while the node runs: its log may lose its last lines if the node is
        # killed at close on a loaded machine.
        assert graph.probe.spin_until(lambda: "odometry jumped" in graph.occ.log(), 10.0), graph.occ.log()
        fresh = OccupancyMap()
        fresh.update(depth, jumped)
        assert np.array_equal(convert.msg_to_occupancy(graph.grids[2.0]), fresh.to_grid_values())
        assert graph.occ.alive() and graph.aco.alive()
    finally:
        graph.close()
    occ_log, aco_log = graph.occ.log(), graph.aco.log()
    assert "depth image dropped: depth image is 64x64, expected 128x128" in occ_log
    assert "depth encoding 'rgb8' is not supported" in occ_log
    assert "odometry jumped" in occ_log
    assert "audio dropped: audio has 1 channels, expected 2" in aco_log
    assert "audio dropped: audio sample rate is 48000 Hz, expected 16000 Hz" in aco_log
    assert "Traceback" not in occ_log + aco_log
