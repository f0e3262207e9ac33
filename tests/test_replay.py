"""`ros2 run avgen_bringup replay`: the perception and policy nodes on a bag, open loop.

The ROS-free core (which messages make a step, where a run starts, the map files) is tested
directly; the tool is run on a bag written from the simulator core with a robot's timing (depth
and odometry a few milliseconds off the audio's stamp), and its maps and waypoints must equal
what the cores and the policy compute in-process on the same data.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from rclpy.serialization import serialize_message

from avgen_bringup import replay_core as core
from avgen_perception.acoustic_map import AcousticMap
from avgen_perception.occupancy import OccupancyMap
from avgen_planner.planner import navigable_mask, waypoint_position
from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config
from avgen_policy.runner import PolicyRunner
from avgen_ros import convert
from avgen_ros2cli.api import bags
from avgen_sim.audio import AudioRenderer
from avgen_sim.env import BatchedNavEnv, EnvConfig
from avgen_sim.episodes import load_split
from avgen_sim.mapserver import read_map_yaml, read_occupancy
from avgen_sim.world import SceneLibrary

ROOT = Path(__file__).resolve().parents[1]
ROS2 = ROOT / "tools" / "bin" / "ros2"
CONFIG = ROOT / "install" / "avgen_bringup" / "share" / "avgen_bringup" / "config"
STEPS, EVERY = 8, 2
DEPTH_OFFSET, ODOM_OFFSET = 0.012, -0.008  # s: a robot's camera and odometry are not in step


def samples(stamps, received=None) -> list[core.Sample]:
    received = received or [int(i * 1e8) for i in range(len(stamps))]
    return [core.Sample(float(s), int(r)) for s, r in zip(stamps, received, strict=True)]


# -- the core --------------------------------------------------------------------------------------
def test_simulator_steps_share_a_stamp_and_make_one_run() -> None:
    t = [0.0, 1.0, 2.0, 3.0]
    plan = core.plan_steps(samples(t), samples(t), samples(t), [(0.0, 0.0, 0.0)] * 4)
    assert [len(r) for r in plan.runs] == [4] and plan.unmatched == plan.duplicates == 0
    assert [(s.stamp, s.audio, s.depth, s.odom) for s in plan.runs[0]] == [(k, k, k, k) for k in t]


def test_a_robots_samples_join_the_nearest_audio_block_within_the_tolerance() -> None:
    audio = samples([10.0, 11.0, 12.0])
    depth = samples([9.97, 10.51, 11.02, 12.2])  # 12.2 is 0.2 s off: no depth for the third block
    odom = samples([9.99, 10.5, 11.01, 12.0])
    plan = core.plan_steps(audio, depth, odom, [(0.0, 0.0, 0.0)] * 4, tolerance=0.05)
    (run,) = plan.runs
    assert [(s.stamp, s.depth, s.odom) for s in run] == [(10.0, 0, 0), (11.0, 2, 2)]
    assert plan.unmatched == 1


def test_a_repeated_step_is_replayed_once() -> None:
    t = [0.0, 1.0, 1.0, 2.0]  # the simulator published step 1 again after a lost action
    plan = core.plan_steps(samples(t), samples(t), samples(t), [(0.0, 0.0, 0.0)] * 4)
    assert [s.stamp for s in plan.runs[0]] == [0.0, 1.0, 2.0] and plan.duplicates == 1
    assert plan.runs[0][1].depth == 1  # the copy received with the audio block, not the other one


@pytest.mark.parametrize(
    ("stamps", "poses", "episodes", "lengths"),
    [
        ([0, 1, 2, 3, 4], [(0, 0, 0)] * 5, [(0.0, "a"), (3.0, "b")], [3, 2]),  # a new episode
        ([5, 6, 7, 0, 1], [(0, 0, 0)] * 5, [], [3, 2]),  # time went backwards
        ([0, 1, 2, 3, 4], [(0, 0, 0), (1, 0, 0), (2, 0, 0), (9, 0, 0), (9, 1, 0)], [], [3, 2]),  # odometry jump
    ],
)
def test_runs_start_at_a_new_episode_a_time_reset_or_an_odometry_jump(stamps, poses, episodes, lengths) -> None:
    t = [float(s) for s in stamps]
    plan = core.plan_steps(samples(t), samples(t), samples(t), poses, episodes)
    assert [len(r) for r in plan.runs] == lengths


def test_decision_steps_and_records() -> None:
    assert core.decision_steps(7, 3) == [0, 3, 6]
    with pytest.raises(ValueError, match="at least 1"):
        core.decision_steps(7, 0)
    mask = np.zeros(81, dtype=bool)
    mask[[40, 31]] = True
    rec = core.waypoint_record(0, 4, 4.0, 3, 31, (1, 0), (1.0, 0.0), (0.0, 0.0, 0.0), mask)
    assert rec["navigable"][31] == rec["navigable"][40] == "1" and rec["navigable"].count("1") == 2
    assert rec["stop"] is False and (rec["offset_forward"], rec["offset_left"]) == (1, 0)
    assert json.loads(json.dumps(rec)) == rec


def test_the_final_map_is_a_map_server_map(tmp_path: Path) -> None:
    values = np.full((40, 40), -1, dtype=np.int8)
    values[5:10, :] = 0
    values[20, 3:30] = 100
    values[30, 4] = 50  # neither free nor occupied in a trinary map: unknown
    core.save_occupancy(tmp_path, "occupancy", values, 0.1, (-2.0, -2.0))
    assert np.array_equal(np.load(tmp_path / "occupancy.npy"), values)
    meta = read_map_yaml(tmp_path / "occupancy.yaml")
    assert (meta.resolution, meta.origin[:2]) == (0.1, (-2.0, -2.0))
    back = read_occupancy(meta)  # row 0 = smallest y again, as the grid
    assert np.array_equal(back == 100, values == 100)
    assert np.array_equal(back == 0, values == 0)
    assert np.array_equal(back == -1, (values == -1) | (values == 50))


def test_planner_parameters_come_from_the_parameter_file_with_overrides() -> None:
    params = core.node_parameters(CONFIG, "planner_node", {"planner.lattice_radius": "12"})
    cfg = core.planner_config(params)
    assert cfg.lattice_radius == 12 and cfg.grid_size == 1.0
    assert core.node_parameters(CONFIG, "occupancy_node")["camera.width"] == 128


# -- the tool on a bag -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tour():
    """A short oracle tour of a benchmark episode from the simulator core: (depth, pose, audio)."""
    ep = load_split("val_unheard")[11]
    cfg = EnvConfig(observations=("depth", "pose", "audio"))
    env = BatchedNavEnv(SceneLibrary(), [ep], 1, cfg, audio=AudioRenderer(), autoreset=False)
    obs = env.reset()
    out = []
    for _ in range(STEPS):
        out.append((obs["depth"][0, ..., 0].copy(), obs["pose"][0].astype(np.float64), obs["audio"][0].copy()))
        obs, _, term, _, _ = env.step(env.oracle_actions_now())
        if term[0]:
            break
    return out


def write_bag(path: Path, tour, topics=("audio", "depth", "odom")) -> Path:
    writer = bags.BagWriter(path)
    types = {
        "audio": ("/avgen/audio", "avgen_msgs/msg/BinauralAudio"),
        "depth": ("/camera/depth/image_raw", "sensor_msgs/msg/Image"),
        "odom": ("/odom", "nav_msgs/msg/Odometry"),
    }
    handles = {}
    for key in topics:
        name, typ = types[key]
        definition = bags.message_definition(typ)
        topic = bags.Topic(name, typ, "cdr", [], bags.type_hash(typ, definition), 0, definition)
        handles[key] = writer.add_topic(topic)
    for k, (depth, pose, audio) in enumerate(tour):
        t = 100.0 + k  # a robot's clock, not the simulator's 0, 1, 2, ...
        received = int((t + 0.05) * 1e9)
        msgs = {
            "odom": convert.pose_to_odom(pose, convert.stamp(t + ODOM_OFFSET)),
            "depth": convert.depth_to_msg(depth, convert.stamp(t + DEPTH_OFFSET), "camera_depth_optical_frame"),
            "audio": convert.audio_to_msg(audio, 16000, convert.stamp(t), "base_link"),
        }
        for i, key in enumerate(topics):
            writer.write(handles[key], received + i, serialize_message(msgs[key]))
    writer.close()
    return path


@pytest.fixture(scope="module")
def av_wan(tmp_path_factory) -> Path:
    torch.manual_seed(7)
    cfg = load_config("av_wan", "cpu")
    return checkpoint.save(
        tmp_path_factory.mktemp("ckpt") / "av_wan.pt", checkpoint.model_payload(build_policy(cfg), cfg)
    )


def replay(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(ROS2), "run", "avgen_bringup", "replay", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.dds
def test_replay_gives_the_maps_and_waypoints_of_the_cores_and_the_policy(tour, av_wan, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag", tour)
    out = tmp_path / "out"
    r = replay(str(bag), "--checkpoint", str(av_wan), "--out", str(out), "--every", str(EVERY))
    assert r.returncode == 0, r.stdout + r.stderr + "".join(p.read_text() for p in (out / "logs").glob("*.log"))
    assert "Traceback" not in r.stderr

    # In-process: the cores and the policy on the same steps, as the nodes compute them.
    torch.set_num_threads(1)
    runner = PolicyRunner(str(av_wan), seed=0)
    planner = core.planner_config(core.node_parameters(CONFIG, "planner_node"))
    occupancy, acoustic, expected = OccupancyMap(), AcousticMap(), []
    for k, (depth, pose, audio) in enumerate(tour):
        occupancy.update(depth, pose)
        acoustic.update(audio, pose)
        if k % EVERY:
            continue
        grid = OccupancyMap.from_grid_values(occupancy.to_grid_values(), occupancy.resolution, occupancy.origin)
        mask = navigable_mask(grid, tuple(pose), planner)
        obs = runner.observation(audio, pose, grid, acoustic.values.copy(), acoustic.config.resolution, mask)
        expected.append((k, runner.decide(obs, pose).index, core.mask_string(mask)))

    assert np.array_equal(np.load(out / "occupancy.npy"), occupancy.to_grid_values())
    assert np.array_equal(np.load(out / "acoustic.npy"), acoustic.values, equal_nan=True)
    lines = [json.loads(x) for x in (out / "waypoints.jsonl").read_text().splitlines()]
    assert [(d["step"], d["index"], d["navigable"]) for d in lines] == expected
    for d in lines:
        assert d["stamp"] == 100.0 + d["step"] and d["frame_id"] == "odom"
        x, y, yaw = tour[d["step"]][1]
        assert np.allclose(d["pose"][:2], (x, y)) and abs(np.angle(np.exp(1j * (d["pose"][2] - yaw)))) < 1e-6
        assert np.allclose(d["target"], waypoint_position(d["index"], tuple(d["pose"]), 1.0), atol=1e-5)
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["steps"], summary["decisions"], summary["runs"]) == (len(tour), len(expected), 1)
    for name in ("occupancy.png", "occupancy.yaml", "acoustic.png", "replay.png"):
        assert (out / name).stat().st_size > 0, name


@pytest.mark.dds
def test_replay_bad_input_is_a_clear_error(tour, av_wan, tmp_path: Path) -> None:
    def fails(r: subprocess.CompletedProcess, *needles: str) -> None:
        assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
        for needle in needles:
            assert needle in r.stderr, r.stderr

    ck = ("--checkpoint", str(av_wan), "--out", str(tmp_path / "o"))
    fails(replay(str(tmp_path / "nope"), *ck), "does not exist")
    no_odom = write_bag(tmp_path / "no_odom", tour[:2], topics=("audio", "depth"))
    fails(replay(str(no_odom), *ck), "has no /odom", "/avgen/audio")
    killed = write_bag(tmp_path / "killed", tour[:2])  # killed before its first chunk was written
    (killed / "metadata.yaml").unlink()
    (killed / "killed.mcap").write_bytes(b"\x89MC")
    fails(replay(str(killed), *ck), "not an MCAP file", "ros2 bag reindex")
    fails(replay(str(no_odom), "--every", "0", *ck), "--every")
