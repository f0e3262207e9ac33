"""The ROS-free parts of bringup: loop timing, exit-status decoding, parameter overrides."""

from __future__ import annotations

import os
import struct

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Header

from avgen_bringup.benchmark import _cpu_per_step, header_stamp
from avgen_bringup.memory import cpu_seconds, tree_cpu_seconds
from avgen_bringup.stack import parse_overrides
from avgen_bringup.supervisor import describe_exit
from avgen_bringup.timing import stage_latencies, steps_per_second
from avgen_msgs.msg import DiscreteAction
from avgen_sim.errors import AvgenError


def test_stage_latency_starts_at_the_last_input() -> None:
    arrivals = {
        "/avgen/audio": {0.0: 10.000, 1.0: 11.000},
        "/camera/depth/image_raw": {0.0: 10.002, 1.0: 11.001},
        "/odom": {0.0: 10.001, 1.0: 11.003},
        "/avgen/action": {0.0: 10.030, 1.0: 11.013},
    }
    s = stage_latencies(arrivals)
    o2a = s["observation_to_action"]
    assert o2a["count"] == 2
    assert o2a["max_ms"] == pytest.approx(28.0)  # 10.030 - max(10.000, 10.002, 10.001)
    assert o2a["p50_ms"] == pytest.approx(19.0)  # (28 + 10) / 2
    nxt = s["action_to_next_observation"]
    assert nxt["count"] == 1 and nxt["max_ms"] == pytest.approx(970.0)  # audio(1.0) - action(0.0)
    assert s["decision_request_to_waypoint"] == {"count": 0}


def test_steps_per_second_leaves_out_resets() -> None:
    # steps 0, 1, 2 of one episode 0.1 s apart, then a reset to stamp 10 after a long pause
    obs = {0.0: 1.0, 1.0: 1.1, 2.0: 1.2, 10.0: 9.0, 11.0: 9.1}
    assert steps_per_second(obs) == pytest.approx(10.0)
    assert steps_per_second({}) == 0.0


def test_header_stamp_read_from_the_serialised_message() -> None:
    msg = DiscreteAction(header=Header(frame_id="base_link"), action=1)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1234, 500_000_000
    assert header_stamp(serialize_message(msg)) == 1234.5
    big_endian = b"\x00\x00\x00\x00" + struct.pack(">iI", 7, 0)
    assert header_stamp(big_endian) == 7.0
    with pytest.raises(ValueError, match="too short"):
        header_stamp(b"\x00\x01")


@pytest.mark.parametrize(
    ("code", "text"),
    [
        (-9, "killed by signal SIGKILL"),
        (247, "killed by signal SIGKILL (exit status 247)"),  # ros2 run: sys.exit(-9)
        (137, "killed by signal SIGKILL (exit status 137)"),  # a shell: 128 + 9
        (1, "exited with code 1"),
        (0, "exited with code 0"),
    ],
)
def test_exit_status_names_the_signal(code: int, text: str) -> None:
    assert describe_exit(code) == text


def test_param_overrides() -> None:
    assert parse_overrides(["sim_node:sim.max_steps=50", "policy_node:seed=3"]) == {
        "sim_node": {"sim.max_steps": "50"},
        "policy_node": {"seed": "3"},
    }
    with pytest.raises(AvgenError, match="expected NODE:NAME=VALUE"):
        parse_overrides(["sim_node.max_steps=5"])
    with pytest.raises(AvgenError, match="unknown node 'planner'"):
        parse_overrides(["planner:x=1"])


def test_the_reference_run_gets_the_users_arguments_without_the_run_specific_ones():
    from avgen_bringup.benchmark import _ratio, _without

    argv = ["--checkpoint", "av_wan", "--json", "x.json", "--kernels=both", "--episodes", "2", "--out", "o"]
    for flag in ("--kernels", "--json", "--out"):
        argv = _without(argv, flag)
    assert argv == ["--checkpoint", "av_wan", "--episodes", "2"]
    assert _ratio(100.0, 40.0) == 2.5 and _ratio(None, 4.0) is None and _ratio(3.0, 0.0) is None


def _fake_proc(root, stats: dict[int, tuple[int, int, int]]):
    """A /proc with ``pid -> (ppid, utime ticks, stime ticks)``; a command name with spaces and ')'."""
    for pid, (ppid, ut, st) in stats.items():
        d = root / str(pid)
        d.mkdir()
        fields = ["S", str(ppid)] + ["0"] * 9 + [str(ut), str(st)] + ["0"] * 30
        (d / "stat").write_text(f"{pid} (py thon) x) " + " ".join(fields) + "\n")
    return root


def test_cpu_of_a_node_counts_its_whole_process_tree(tmp_path) -> None:
    tick = os.sysconf("SC_CLK_TCK")
    proc = _fake_proc(tmp_path, {10: (1, 3 * tick, tick), 11: (10, 2 * tick, 0), 12: (99, 50 * tick, 0)})
    assert cpu_seconds(10, proc) == pytest.approx(4.0)
    assert tree_cpu_seconds(10, proc) == pytest.approx(6.0)  # the wrapper and the node under it
    assert cpu_seconds(13, proc) is None  # gone


def test_cpu_per_step_leaves_out_a_node_restarted_between_the_snapshots() -> None:
    before = {"sim_node": (10, 1.0), "planner_node": (20, 2.0), "policy_node": (None, 0.0)}
    after = {"sim_node": (10, 1.5), "planner_node": (21, 0.1), "policy_node": (30, 0.5)}
    out = _cpu_per_step(before, after, 100)
    assert out == {"sim_node": 5.0, "planner_node": None, "policy_node": None, "all": 5.0}
    assert _cpu_per_step(before, after, 0)["sim_node"] is None  # no timed step: no figure
