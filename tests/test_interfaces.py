"""Every avgen_msgs interface survives rclpy (CDR) serialization with its field values intact.

The interfaces are enumerated from the ament index, so a new .msg / .srv is covered without
editing this file. Values are random (seeded) and non-default, including NaN-free floats at
float32 precision, full-range integers, unicode strings and long sequences.
"""

from __future__ import annotations

import importlib
import math
import random

import numpy as np
import pytest
from ament_index_python import get_resource
from rclpy.serialization import deserialize_message, serialize_message

INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1),
    "uint8": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
    "octet": (0, 255),
    "char": (0, 255),
}


def _interfaces() -> list[str]:
    content, _ = get_resource("rosidl_interfaces", "avgen_msgs")
    names = [
        line.rsplit(".", 1)[0] for line in content.splitlines() if "_" not in line and line.endswith((".msg", ".srv"))
    ]
    return sorted(set(names))


def _classes(name: str) -> list[type]:
    kind, type_name = name.split("/")
    module = importlib.import_module(f"avgen_msgs.{kind}")
    cls = getattr(module, type_name)
    return [cls.Request, cls.Response] if kind == "srv" else [cls]


def _value(type_str: str, rng: random.Random):
    if type_str.startswith("sequence<"):
        inner = type_str[len("sequence<") : -1].split(",")[0]
        return [_value(inner, rng) for _ in range(rng.randint(1, 300))]
    if type_str.endswith("]"):
        inner, size = type_str[:-1].split("[")
        return [_value(inner, rng) for _ in range(int(size))]
    if type_str in INT_RANGES:
        lo, hi = INT_RANGES[type_str]
        return rng.choice([lo, hi, rng.randint(lo, hi)])
    if type_str in ("float", "double"):
        value = rng.uniform(-1e6, 1e6)
        return float(np.float32(value)) if type_str == "float" else value
    if type_str == "boolean":
        return rng.random() < 0.5
    if type_str in ("string", "wstring") or type_str.startswith("string<"):
        return "".join(rng.choice("abcxyz/_-é 0123") for _ in range(rng.randint(1, 40)))
    pkg, _, msg = type_str.partition("/")
    cls = getattr(importlib.import_module(f"{pkg}.msg"), msg)
    return _fill(cls(), rng)


def _fill(msg, rng: random.Random):
    for field, type_str in msg.get_fields_and_field_types().items():
        setattr(msg, field, _value(type_str, rng))
    return msg


def _as_plain(value):
    """Messages and arrays -> nested Python lists / dicts, for exact comparison."""
    if hasattr(value, "get_fields_and_field_types"):
        return {f: _as_plain(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        items = value.tolist() if hasattr(value, "tolist") else list(value)
        return [_as_plain(v) for v in items]
    return value


def test_package_has_the_interfaces_the_graph_needs():
    names = _interfaces()
    for required in (
        "msg/BinauralAudio",
        "msg/DiscreteAction",
        "msg/Waypoint",
        "msg/AcousticGrid",
        "msg/EpisodeStatus",
        "msg/DecisionRequest",
        "srv/ResetEpisode",
    ):
        assert required in names


@pytest.mark.parametrize("name", _interfaces())
def test_round_trip_keeps_every_field(name: str):
    rng = random.Random(name)
    for cls in _classes(name):
        original = _fill(cls(), rng)
        data = serialize_message(original)
        copy = deserialize_message(data, cls)
        assert _as_plain(copy) == _as_plain(original)
        assert copy == original


def test_discrete_action_constants_match_soundspaces():
    from avgen_msgs.msg import DiscreteAction

    assert (DiscreteAction.STOP, DiscreteAction.MOVE_FORWARD, DiscreteAction.TURN_LEFT, DiscreteAction.TURN_RIGHT) == (
        0,
        1,
        2,
        3,
    )


def test_binaural_audio_one_second_block_round_trips_bit_exact():
    from avgen_msgs.msg import BinauralAudio

    rng = np.random.default_rng(0)
    audio = rng.standard_normal((2, 16000)).astype(np.float32)
    msg = BinauralAudio(sample_rate=16000, channels=2, samples_per_channel=16000)
    msg.data = audio.ravel()  # planar: left then right
    copy = deserialize_message(serialize_message(msg), BinauralAudio)
    back = np.asarray(copy.data, dtype=np.float32).reshape(copy.channels, copy.samples_per_channel)
    assert np.array_equal(back, audio)
    assert not any(math.isnan(v) for v in back[:, :10].ravel())


def test_fast_occupancy_serialisation_decodes_as_rclpy_encodes() -> None:
    """The rosbags-built CDR of an occupancy grid is what rclpy would send: same length, and
    rclpy's own deserializer reads back every field. (Bytes are not compared one for one: rclpy
    leaves CDR alignment padding uninitialised, so its output differs from run to run there.)"""
    import numpy as np
    from rclpy.serialization import deserialize_message, serialize_message

    from avgen_ros import convert

    values = np.random.default_rng(1).integers(-1, 101, (400, 400)).astype(np.int8)
    for frame, t, origin in (("odom", 17.5, (-20.0, -20.05)), ("a_longer_frame", 0.0, (1.0, 2.0))):
        msg = convert.occupancy_to_msg(values, 0.1, origin, convert.stamp(t), frame)
        fast = convert.occupancy_to_cdr(values, 0.1, origin, convert.stamp(t), frame)
        reference = serialize_message(msg)
        assert len(fast) == len(reference)
        back, expected = deserialize_message(fast, type(msg)), deserialize_message(reference, type(msg))
        assert back.header == expected.header and back.info == expected.info
        assert (convert.msg_to_occupancy(back) == values).all() and back.header.frame_id == frame


def test_growing_path_appends_only_new_poses() -> None:
    from avgen_ros import convert

    path = convert.GrowingPath()
    first = path.extend([(0.0, 0.0), (1.0, 0.0)], convert.stamp(3.0), "odom")
    kept = first.poses[0]
    msg = path.extend([(1.0, 1.0)], convert.stamp(4.0), "odom")
    assert len(path) == 3 and msg.poses[0] is kept  # earlier poses are not rebuilt
    assert [(p.pose.position.x, p.pose.position.y) for p in msg.poses] == [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]
    assert [p.header.stamp.sec for p in msg.poses] == [3, 3, 4] and msg.header.stamp.sec == 4
    assert msg.header.frame_id == "odom" and all(p.pose.orientation.w == 1.0 for p in msg.poses)
    assert (
        convert.path_msg([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], convert.stamp(4.0), "odom").poses[2].pose
        == msg.poses[2].pose
    )


def test_stamped_pose_warns_and_drops_bad_odometry() -> None:
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Odometry

    from avgen_ros import convert

    warnings: list[str] = []
    msg = convert.pose_to_odom((1.0, -2.0, 0.5), Time(sec=3, nanosec=500_000_000))
    stamp, pose = convert.stamped_pose(msg, warnings.append)
    assert stamp == 3.5 and np.allclose(pose, [1.0, -2.0, 0.5]) and not warnings
    bad = Odometry()
    bad.pose.pose.position.x = float("nan")
    assert convert.stamped_pose(bad, warnings.append) is None
    assert warnings == ["odometry dropped: odometry pose contains NaN or Inf"]
