"""sim_node over DDS: ResetEpisode in its three modes, stamped observations, actions applied only
when they answer the current step, re-publication after silence, bad requests answered without
a crash, run-time parameters (``ros2 param set``) applied or refused with the reason."""

from __future__ import annotations

from pathlib import Path

import pytest
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rosgraph import NodeProcess, Probe
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image

from avgen_msgs.msg import BinauralAudio, DiscreteAction, EpisodeStatus
from avgen_msgs.srv import ResetEpisode
from avgen_ros import convert, qos
from avgen_sim.episodes import load_split

pytestmark = pytest.mark.dds
MAPS = Path(__file__).resolve().parents[2] / "shared" / "maps"


@pytest.fixture
def sim(tmp_path):
    node = NodeProcess("avgen_sim", "sim_node", "-p", "republish_after:=0.5", log_dir=tmp_path)
    probe = Probe("driver")
    got: dict[str, list] = {"audio": [], "depth": [], "info": [], "odom": [], "status": [], "clock": [], "traj": []}
    n = probe.node
    n.create_subscription(BinauralAudio, "/avgen/audio", got["audio"].append, qos.SENSOR)
    n.create_subscription(Image, "/camera/depth/image_raw", got["depth"].append, qos.SENSOR)
    n.create_subscription(CameraInfo, "/camera/depth/camera_info", got["info"].append, qos.SENSOR)
    n.create_subscription(Odometry, "/odom", got["odom"].append, qos.SENSOR)
    n.create_subscription(EpisodeStatus, "/avgen/episode", got["status"].append, qos.COMMAND)
    n.create_subscription(Clock, "/clock", got["clock"].append, qos.CLOCK)
    n.create_subscription(PathMsg, "/avgen/trajectory", got["traj"].append, qos.COMMAND)
    action = n.create_publisher(DiscreteAction, "/avgen/action", qos.COMMAND)
    client = n.create_client(ResetEpisode, "/avgen/reset_episode")
    assert probe.spin_until(client.service_is_ready, 60.0), node.log()
    probe.wait_for_subscribers(action)
    yield probe, node, got, action, client
    probe.close()
    assert node.stop() == 0, node.log()


def reset(probe: Probe, client, **fields) -> ResetEpisode.Response:
    """Call ResetEpisode; sent again after 15 s without an answer, up to 60 s. A request sent just
    after discovery can be lost while the client's response reader is still being matched (a
    clean-clone CI run lost the first request of a test this way). A repeated reset aborts the
    episode the first one started, so the wait is long enough for a slow first reset (the scene
    library is built then) on a loaded 2-core machine."""
    request = ResetEpisode.Request(**fields)
    for _ in range(4):
        future = client.call_async(request)
        if probe.spin_until(future.done, 15.0):
            return future.result()
        client.remove_pending_request(future)
    raise AssertionError(f"no answer to ResetEpisode {fields} within 60 s")


def stamps(msgs) -> set[float]:
    return {convert.seconds(m.header.stamp) for m in msgs}


def test_benchmark_episode_steps_on_current_actions_only(sim) -> None:
    probe, _node, got, action, client = sim
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_BENCHMARK, split="test_unheard", index=5)
    assert r.success, r.message
    assert r.episode_id == load_split("test_unheard")[5].episode_id and r.max_steps == 500
    assert probe.spin_until(lambda: got["audio"] and got["depth"] and got["odom"] and got["info"], 30.0)
    t0 = convert.seconds(got["audio"][-1].header.stamp)
    audio = convert.msg_to_audio(got["audio"][-1], 16000)
    assert audio.shape == (2, 16000)
    assert got["depth"][-1].encoding == "32FC1" and got["depth"][-1].height == 128
    odom = got["odom"][-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert odom.pose.pose.position.x == 0.0 and odom.pose.pose.position.y == 0.0  # the start is the odom origin

    def send(stamp: float, value: int) -> None:
        msg = DiscreteAction(action=value)
        msg.header.stamp, msg.header.frame_id = convert.stamp(stamp), "base_link"
        action.publish(msg)

    send(t0 + 5.0, DiscreteAction.TURN_LEFT)  # from the future: ignored
    send(t0 - 1.0, DiscreteAction.TURN_LEFT)  # stale: ignored
    send(t0, DiscreteAction.TURN_LEFT)  # answers step t0: applied
    assert probe.spin_until(lambda: t0 + 1.0 in stamps(got["audio"]) and t0 + 1.0 in stamps(got["odom"]), 30.0)
    running = [s for s in got["status"] if s.episode_id == r.episode_id]
    assert probe.spin_until(lambda: any(s.step == 1 for s in got["status"]), 10.0)
    assert all(s.step <= 1 for s in running), "a stale or future action was applied"
    assert t0 + 2.0 not in stamps(got["audio"])
    # silence: the sim re-publishes the current step (same stamp) instead of waiting forever
    n_before = sum(1 for m in got["odom"] if convert.seconds(m.header.stamp) == t0 + 1.0)
    assert probe.spin_until(
        lambda: sum(1 for m in got["odom"] if convert.seconds(m.header.stamp) == t0 + 1.0) > n_before, 10.0
    )
    assert got["clock"] and max(convert.seconds(c.clock) for c in got["clock"]) == t0 + 1.0

    send(t0 + 1.0, DiscreteAction.STOP)
    assert probe.spin_until(
        lambda: any(s.state != EpisodeStatus.STATE_RUNNING and s.episode_id == r.episode_id for s in got["status"]),
        30.0,
    )
    final = [s for s in got["status"] if s.state != EpisodeStatus.STATE_RUNNING][-1]
    assert final.reason in ("wrong_stop", "success") and final.step == 2
    assert list(final.actions) == [DiscreteAction.TURN_LEFT, DiscreteAction.STOP]
    assert 0.0 <= final.spl <= 1.0 and final.distance_to_goal > 0
    # the trajectory (throttled for RViz) is always published at the last step: start + 2 steps
    assert probe.spin_until(lambda: got["traj"] and convert.seconds(got["traj"][-1].header.stamp) == t0 + 2.0, 10.0)
    assert len(got["traj"][-1].poses) == 3 and got["traj"][-1].header.frame_id == "odom"


def test_bad_requests_are_answered_and_the_node_lives(sim) -> None:
    probe, node, _got, action, client = sim
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_BENCHMARK, split="test_unheard", index=10**6)
    assert not r.success and "test_unheard has episodes 0.." in r.message
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_BENCHMARK, split="nonsense", index=0)
    assert not r.success and "nonsense" in r.message
    r = reset(probe, client, mode=7)
    assert not r.success and "mode" in r.message
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_CUSTOM, map_yaml="/no/such/map.yaml")
    assert not r.success and "/no/such/map.yaml" in r.message
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_CUSTOM, seed=3, sound="no_such_sound")
    assert not r.success and "no_such_sound" in r.message
    assert node.alive()
    bad = DiscreteAction(action=9)
    action.publish(bad)  # no episode running and out of range: dropped with a warning
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_RANDOM, seed=4)
    assert r.success, r.message
    assert r.episode_id.startswith("train/")
    assert node.alive(), node.log()


@pytest.mark.skipif(not (MAPS / "tb3_sandbox.yaml").exists(), reason="the shared Nav2 maps are not here")
def test_custom_episode_in_a_nav2_map(sim) -> None:
    probe, _node, got, _action, client = sim
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_CUSTOM, map_yaml=str(MAPS / "tb3_sandbox.yaml"), seed=1)
    assert r.success, r.message
    assert probe.spin_until(lambda: any(s.episode_id == r.episode_id for s in got["status"]), 30.0)
    status = [s for s in got["status"] if s.episode_id == r.episode_id][-1]
    assert "tb3_sandbox" in status.scene_id and status.geodesic_start > 0


def set_parameters(probe: Probe, params: AsyncParameterClient, **values) -> list:
    """Set parameters of sim_node as ``ros2 param set`` does; the results, in the given order."""
    future = params.set_parameters([Parameter(k.replace("__", "."), value=v) for k, v in values.items()])
    assert probe.spin_until(future.done, 30.0)
    return list(future.result().results)


def test_run_time_parameters_change_the_running_node(sim) -> None:
    probe, node, got, action, client = sim
    params = AsyncParameterClient(probe.node, "sim_node")
    assert probe.spin_until(params.services_are_ready, 30.0)
    # bad values and start-up-only parameters are refused with the reason; nothing changes
    (bad,) = set_parameters(probe, params, republish_after=-1.0)
    assert not bad.successful and "republish_after out of range" in bad.reason, bad.reason  # its descriptor's range
    (zero,) = set_parameters(probe, params, sim__max_steps=0)
    assert not zero.successful and "max_steps must be at least 1, got 0" in zero.reason
    (fixed,) = set_parameters(probe, params, camera_frame="elsewhere")
    assert (
        not fixed.successful
        and "camera_frame is read at start-up only (when sim_node is configured): restart sim_node" in fixed.reason
    )
    assert node.alive(), node.log()
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_BENCHMARK, split="test_unheard", index=2)
    assert r.success and r.max_steps == 500, r.message
    # max_steps: the running episode keeps its limit, the next one has the new one and ends there
    (ok,) = set_parameters(probe, params, sim__max_steps=2)
    assert ok.successful, ok.reason
    first = r.episode_id
    r = reset(probe, client, mode=ResetEpisode.Request.MODE_BENCHMARK, split="test_unheard", index=3)
    assert r.success and r.max_steps == 2, r.message

    def aborted():
        return [s for s in got["status"] if s.episode_id == first and s.reason.startswith("aborted")]

    assert probe.spin_until(aborted, 10.0)
    assert aborted()[-1].max_steps == 500  # the episode that was running when it changed

    # The new episode's step 0 is stamped as its first (reliable) status; the last audio received may
    # still be the aborted episode's, so it cannot tell the stamp.
    def started():
        return [s for s in got["status"] if s.episode_id == r.episode_id and s.step == 0]

    assert probe.spin_until(started, 30.0)
    t0 = convert.seconds(started()[0].header.stamp)
    for k in range(2):
        assert probe.spin_until(lambda k=k: t0 + k in stamps(got["audio"]), 30.0)
        msg = DiscreteAction(action=DiscreteAction.TURN_LEFT)
        msg.header.stamp, msg.header.frame_id = convert.stamp(t0 + k), "base_link"
        action.publish(msg)
    assert probe.spin_until(
        lambda: any(s.episode_id == r.episode_id and s.state != EpisodeStatus.STATE_RUNNING for s in got["status"]),
        30.0,
    )
    final = [s for s in got["status"] if s.episode_id == r.episode_id][-1]
    assert (final.reason, final.step) == ("max_steps", 2)
    # an accepted value is what the node reports from then on
    (faster,) = set_parameters(probe, params, republish_after=0.1)
    assert faster.successful, faster.reason
    values = params.get_parameters(["republish_after", "sim.max_steps", "camera_frame"])
    assert probe.spin_until(values.done, 30.0)
    assert [parameter_value_to_python(v) for v in values.result().values] == [0.1, 2, "camera_depth_optical_frame"]
    assert node.alive(), node.log()
