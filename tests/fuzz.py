"""A seeded corpus of malformed messages for every input of the nodes (issue 23, message fuzzing).

Each ``Corpus`` method returns ``(cause, message)``: ``cause`` names the mutation ("valid" for a
well-formed message), so a crash reads as "depth/step short crashed". The mutations are what a
flaky sensor, a buggy peer or a hostile one can put on the wire: wrong lengths and shapes, NaN /
Inf, huge arrays, wrong encodings, out-of-range enums and indices, stamps going backwards or far
into the future, odometry jumps. Only values the message types accept can be sent (rclpy checks
field types and ranges when a field is set), so "out of range" means out of the meaning, e.g. a
uint8 action of 200.

``run_core`` feeds messages to in-process handlers (the conversion and core calls a node makes,
no DDS) and counts what was accepted, refused with the project's error (AvgenError) and what
raised anything else (a crash of the node). ``SUMMARY`` collects the counts for the acceptance
line ``fuzzed messages: N crashes: 0``.
"""

from __future__ import annotations

import math
import random
import traceback
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from action_msgs.srv import CancelGoal
from builtin_interfaces.msg import Time
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import Image

from avgen_common.errors import AvgenError
from avgen_msgs.action import FindSound
from avgen_msgs.msg import (
    AcousticGrid,
    BinauralAudio,
    DecisionRequest,
    DiscreteAction,
    EpisodeStatus,
    Heartbeat,
    Waypoint,
)
from avgen_msgs.srv import ResetEpisode
from avgen_ros import convert

INT32_MAX, UINT32_MAX = 2**31 - 1, 2**32 - 1
SAME_SCENE = (0, 11, 22, 33)  # test_unheard episodes in one home: a reset to them builds no new scene
BAD_FLOATS = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300, 0.0, -0.0)


@dataclass
class Counts:
    """What one fuzz run did: messages by outcome, crashes with their tracebacks."""

    sent: int = 0
    accepted: int = 0
    refused: int = 0
    causes: Counter = field(default_factory=Counter)
    crashes: list[str] = field(default_factory=list)

    def add(self, other: Counts) -> None:
        self.sent += other.sent
        self.accepted += other.accepted
        self.refused += other.refused
        self.causes.update(other.causes)
        self.crashes += other.crashes


# Fuzz counts of this process, for the summary line test_fuzz_messages.py prints (one per run).
SUMMARY: list[tuple[str, int, int]] = []  # (part, messages, crashes)


def record(part: str, messages: int, crashes: int) -> None:
    SUMMARY.append((part, messages, crashes))


def summary_line() -> str | None:
    if not SUMMARY:
        return None
    n, crashes = sum(s[1] for s in SUMMARY), sum(s[2] for s in SUMMARY)
    parts = ", ".join(f"{p} {m}" for p, m, _ in SUMMARY)
    return f"fuzzed messages: {n} crashes: {crashes} ({parts})"


def run_core(handlers: dict[str, Callable[[Any], Any]], messages: Iterable[tuple[str, str, Any]]) -> Counts:
    """Feed ``(input, cause, message)`` to ``handlers[input]``: an AvgenError is a clean refusal,
    any other exception a crash (what would end the node's spin)."""
    counts = Counts()
    for name, cause, msg in messages:
        counts.sent += 1
        counts.causes[f"{name}/{cause}"] += 1
        try:
            handlers[name](msg)
        except AvgenError as exc:
            if not str(exc):
                counts.crashes.append(f"{name}/{cause}: refused without a reason")
            counts.refused += 1
        except Exception:  # the point: anything else is a crash
            counts.crashes.append(f"{name}/{cause}: {traceback.format_exc(limit=6)}")
        else:
            counts.accepted += 1
    return counts


class Corpus:
    """Seeded generators of valid and malformed messages; ``valid_share`` of them well-formed."""

    def __init__(
        self,
        seed: int,
        valid_share: float = 0.2,
        depth_shape: tuple[int, int] = (128, 128),
        sample_rate: int = 16000,
        grid_cells: int = 400,
        cell_size: float = 0.1,
        acoustic_cells: int = 101,
        huge_share: float = 0.01,
    ) -> None:
        self.rng = random.Random(seed)
        self.np = np.random.default_rng(seed)
        self.valid_share = valid_share
        self.depth_shape = depth_shape
        self.sample_rate = sample_rate
        self.grid_cells = grid_cells
        self.cell_size = cell_size
        self.acoustic_cells = acoustic_cells
        self.huge_share = huge_share  # of multi-MB arrays (messages whose mutation starts "huge ")
        self.t = 100.0  # the stamp of the valid stream: one step (1 s) per valid message
        self.pose = np.zeros(3)
        self._depth = (1.0 + 2.0 * self.np.random(depth_shape)).astype(np.float32)
        self._audio = (0.1 * self.np.standard_normal((2, sample_rate))).astype(np.float32)

    # -- helpers ------------------------------------------------------------------------------
    def _pick(self, mutations: dict[str, Callable[[], Any]], valid: Callable[[], Any]) -> tuple[str, Any]:
        r = self.rng.random()
        if r < self.valid_share:
            return "valid", valid()
        huge = [k for k in mutations if k.startswith("huge ")]
        if huge and r < self.valid_share + self.huge_share:  # multi-MB: rare, they cost most of the time
            name = self.rng.choice(huge)
            return name, mutations[name]()
        name = self.rng.choice(sorted(k for k in mutations if k not in huge))
        return name, mutations[name]()

    def stamp(self) -> Time:
        """Mostly the valid stream's stamp; sometimes backwards, far in the future, at 0, or with
        nanoseconds beyond one second."""
        r = self.rng.random()
        if r < 0.7:
            return convert.stamp(self.t)
        return self.rng.choice(
            [
                Time(sec=0, nanosec=0),
                convert.stamp(max(self.t - self.rng.uniform(1, 100), 0.0)),
                Time(sec=INT32_MAX, nanosec=999_999_999),
                Time(sec=-INT32_MAX - 1, nanosec=0),
                Time(sec=int(self.t), nanosec=UINT32_MAX),
                convert.stamp(self.t + self.rng.uniform(1, 1e6)),
            ]
        )

    def step(self) -> float:
        """Advance the valid stream by one step (a small, plausible move)."""
        self.t += 1.0
        self.pose = self.pose + np.array([self.rng.choice([0.0, 1.0]), 0.0, self.rng.choice([0.0, math.pi / 2])])
        self.pose[2] = math.atan2(math.sin(self.pose[2]), math.cos(self.pose[2]))
        return self.t

    def _float(self) -> float:
        return self.rng.choice(BAD_FLOATS)

    # -- sensor_msgs/Image (depth) -------------------------------------------------------------
    def depth_valid(self, t: float | None = None) -> Image:
        return convert.depth_to_msg(self._depth, convert.stamp(self.t if t is None else t), "camera")

    def depth(self) -> tuple[str, Image]:
        h, w = self.depth_shape

        def image(height: int, width: int, encoding: str = "32FC1", itemsize: int = 4, data: bytes | None = None):
            msg = Image(height=height, width=width, encoding=encoding, step=width * itemsize)
            msg.header.stamp = self.stamp()
            msg.data = data if data is not None else bytes(height * width * itemsize)
            return msg

        def values(v: float) -> Image:
            d = self._depth.copy()
            d[self.np.random(d.shape) < 0.3] = v
            msg = convert.depth_to_msg(d, self.stamp(), "camera")
            return msg

        def with_(**fields) -> Callable[[], Image]:
            def make() -> Image:
                msg = self.depth_valid()
                msg.header.stamp = self.stamp()
                for k, v in fields.items():
                    setattr(msg, k, v() if callable(v) else v)
                return msg

            return make

        mutations = {
            "wrong size": lambda: image(self.rng.randint(0, 300), self.rng.randint(0, 300)),
            "empty": lambda: image(0, 0),
            "zero width": lambda: image(h, 0),
            "rgb8": lambda: image(h, w, "rgb8", 3),
            "mono8": lambda: image(h, w, "mono8", 1),
            "bgra8": lambda: image(h, w, "bgra8", 4),
            "unknown encoding": lambda: image(h, w, self.rng.choice(["", "32FC2", "64FC1", "16SC1", "\u00e9\x01"])),
            "16UC1 right size": lambda: image(h, w, "16UC1", 2, self.np.integers(0, 5000, h * w, np.uint16).tobytes()),
            "16UC1 wrong size": lambda: image(h // 2, w * 3, "16UC1", 2),
            "16UC1 as 32FC1 data": lambda: image(h, w, "32FC1", 2, bytes(h * w * 2)),
            "step short": with_(step=lambda: self.rng.randint(0, w * 4 - 1)),
            "step long": with_(step=lambda: self.rng.choice([w * 4 + 1, w * 8, UINT32_MAX])),
            "data short": with_(data=lambda: bytes(self.rng.randint(0, h * w * 4 - 1))),
            "data long": with_(data=lambda: bytes(h * w * 4 + self.rng.randint(1, 4096))),
            "height lies": with_(height=lambda: self.rng.choice([h + 1, UINT32_MAX, 0])),
            "width lies": with_(width=lambda: self.rng.choice([w + 1, UINT32_MAX, 0]), step=w * 4),
            "big endian": with_(is_bigendian=lambda: self.rng.choice([1, 7, 255])),
            "NaN pixels": lambda: values(math.nan),
            "Inf pixels": lambda: values(math.inf),
            "negative pixels": lambda: values(-self.rng.uniform(0, 1e30)),
            "far pixels": lambda: values(3e38),
            "all NaN": lambda: convert.depth_to_msg(np.full((h, w), np.nan, np.float32), self.stamp(), "camera"),
        }
        mutations["huge image"] = lambda: image(2048, 2048)
        return self._pick(mutations, self.depth_valid)

    # -- avgen_msgs/BinauralAudio --------------------------------------------------------------
    def audio_valid(self, t: float | None = None) -> BinauralAudio:
        return convert.audio_to_msg(self._audio, self.sample_rate, convert.stamp(self.t if t is None else t), "base")

    def audio(self) -> tuple[str, BinauralAudio]:
        n = self.sample_rate

        def block(channels: int, samples: int, values: np.ndarray | None = None, rate: int | None = None):
            a = np.zeros(channels * samples, np.float32) if values is None else values
            msg = BinauralAudio(sample_rate=rate or n, channels=channels, samples_per_channel=samples)
            msg.header.stamp = self.stamp()
            msg.data = convert._array("f", a.astype(np.float32))
            return msg

        def spiked(v: float) -> BinauralAudio:
            a = self._audio.copy()
            a[:, self.rng.randrange(n)] = v
            return block(2, n, a.ravel())

        mutations = {
            "mono": lambda: block(1, n),
            "no channels": lambda: block(0, n, np.zeros(0)),
            "many channels": lambda: block(self.rng.choice([3, 8, 255]), n // 8),
            "wrong rate": lambda: block(2, n, None, self.rng.choice([1, 8000, 44100, 48000, UINT32_MAX])),
            "zero rate": self._zero_rate,
            "length lies": lambda: block(2, n, np.zeros(2 * n - self.rng.randint(1, 100))),
            "samples lie": lambda: self._samples_lie(),
            "no samples": lambda: block(2, 0, np.zeros(0)),
            "short": lambda: block(2, self.rng.randint(1, n - 1)),
            "long": lambda: block(2, self.rng.randint(n + 1, 2 * n)),
            "NaN sample": lambda: spiked(math.nan),
            "Inf sample": lambda: spiked(-math.inf),
            "loud samples": lambda: block(2, n, np.full(2 * n, 3e38)),
            "silence": lambda: block(2, n),
        }
        mutations["huge block"] = lambda: block(2, 60 * n)
        return self._pick(mutations, self.audio_valid)

    def _zero_rate(self) -> BinauralAudio:
        msg = self.audio_valid()
        msg.sample_rate = 0
        return msg

    def _samples_lie(self) -> BinauralAudio:
        msg = self.audio_valid()
        msg.header.stamp = self.stamp()
        msg.samples_per_channel = self.rng.choice([0, 1, self.sample_rate + 1, UINT32_MAX])
        return msg

    # -- nav_msgs/Odometry ---------------------------------------------------------------------
    def odom_valid(self, t: float | None = None, pose: np.ndarray | None = None) -> Odometry:
        return convert.pose_to_odom(self.pose if pose is None else pose, convert.stamp(self.t if t is None else t))

    def odom(self) -> tuple[str, Odometry]:
        def msg_with(x: float = 0.0, y: float = 0.0, q: tuple[float, float, float, float] | None = None) -> Odometry:
            msg = convert.pose_to_odom(self.pose + np.array([x, y, 0.0]), self.stamp())
            if q is not None:
                o = msg.pose.pose.orientation
                o.x, o.y, o.z, o.w = q
            return msg

        jump = lambda d: msg_with(x=d * self.rng.choice([-1, 1]))  # noqa: E731
        mutations = {
            "NaN position": lambda: msg_with(x=math.nan),
            "Inf position": lambda: msg_with(y=-math.inf),
            "bad orientation": lambda: msg_with(q=tuple(self._float() for _ in range(4))),
            "zero quaternion": lambda: msg_with(q=(0.0, 0.0, 0.0, 0.0)),
            "unnormalised quaternion": lambda: msg_with(q=(0.0, 0.0, 50.0, 3.0)),
            "jump 25 m": lambda: jump(25.0),
            "jump 1e6 m": lambda: jump(1e6),
            "jump 1e300 m": lambda: jump(1e300),
            "tiny move": lambda: msg_with(x=1e-300),
        }
        return self._pick(mutations, lambda: self.odom_valid())

    # -- nav_msgs/OccupancyGrid ----------------------------------------------------------------
    def occupancy_valid(self, t: float | None = None, values: np.ndarray | None = None) -> OccupancyGrid:
        n = self.grid_cells
        if values is None:
            values = np.full((n, n), -1, np.int8)
            values[n // 2 - 20 : n // 2 + 20, n // 2 - 20 : n // 2 + 20] = 0
        o = -(n // 2 + 0.5) * self.cell_size
        return convert.occupancy_to_msg(values, self.cell_size, (o, o), convert.stamp(self.t if t is None else t))

    def occupancy(self) -> tuple[str, OccupancyGrid]:
        n = self.grid_cells

        def grid(width: int, height: int, cells: int | None = None, values: np.ndarray | None = None) -> OccupancyGrid:
            msg = self.occupancy_valid()
            msg.header.stamp = self.stamp()
            msg.info.width, msg.info.height = width, height
            count = width * height if cells is None else cells
            data = np.zeros(count, np.int8) if values is None else values
            msg.data = convert._array("b", data.astype(np.int8))
            o = -(max(width, 1) // 2 + 0.5) * self.cell_size
            msg.info.origin.position.x = msg.info.origin.position.y = o
            return msg

        def field_(set_: Callable[[OccupancyGrid], None]) -> Callable[[], OccupancyGrid]:
            def make() -> OccupancyGrid:
                msg = self.occupancy_valid()
                msg.header.stamp = self.stamp()
                set_(msg)
                return msg

            return make

        def resolution(m: OccupancyGrid) -> None:
            m.info.resolution = self.rng.choice([0.0, -0.1, math.nan, math.inf, 1e-30, 1e30])

        def origin(m: OccupancyGrid) -> None:
            m.info.origin.position.x = self.rng.choice([math.nan, math.inf, 1e9, 0.0])

        mutations = {
            "data lies": lambda: grid(n, n, n * n - self.rng.randint(1, n)),
            "not square": lambda: grid(n, n // 2),
            "other size": lambda: grid(m := self.rng.choice([1, 3, 64, 401]), m),
            "empty": lambda: grid(0, 0),
            "width lies": lambda: grid(UINT32_MAX, 1, 1),
            "resolution": field_(resolution),
            "origin": field_(origin),
            "values out of range": lambda: grid(n, n, None, self.np.integers(-128, 128, n * n)),
        }
        mutations["huge grid"] = lambda: grid(3001, 3001)
        return self._pick(mutations, lambda: self.occupancy_valid())

    # -- avgen_msgs/AcousticGrid ---------------------------------------------------------------
    def acoustic_valid(self, t: float | None = None) -> AcousticGrid:
        n = self.acoustic_cells
        values = np.full((n, n), np.nan, np.float32)
        values[n // 2, n // 2] = 0.01
        o = -(n // 2 + 0.5)
        return convert.acoustic_to_msg(values, 1.0, (o, o), convert.stamp(self.t if t is None else t))

    def acoustic(self) -> tuple[str, AcousticGrid]:
        n = self.acoustic_cells

        def grid(width: int, height: int, values: np.ndarray | None = None, res: float = 1.0) -> AcousticGrid:
            msg = AcousticGrid()
            msg.header.stamp = self.stamp()
            msg.info.width, msg.info.height, msg.info.resolution = width, height, res
            v = np.full(width * height, np.nan, np.float32) if values is None else values.astype(np.float32)
            msg.data = convert._array("f", v)
            return msg

        mutations = {
            "data lies": lambda: grid(n, n, np.zeros(n * n - 1)),
            "not square": lambda: grid(n, n - 2),
            "even size": lambda: grid(100, 100),
            "other size": lambda: grid(m := self.rng.choice([1, 3, 21, 301]), m),
            "empty": lambda: grid(0, 0),
            "resolution": lambda: grid(n, n, None, self.rng.choice([0.0, -1.0, math.nan, math.inf, 1e-30, 1e30])),
            "Inf values": lambda: grid(n, n, np.full(n * n, math.inf)),
            "negative values": lambda: grid(n, n, np.full(n * n, -1e30)),
        }
        mutations["huge grid"] = lambda: grid(2001, 2001)
        return self._pick(mutations, self.acoustic_valid)

    # -- avgen_msgs: waypoints, requests, statuses, actions ------------------------------------
    def waypoint(self, request_id: int = 1) -> tuple[str, Waypoint]:
        def make(index: int = 12, rid: int = request_id, **fields) -> Waypoint:
            msg = Waypoint(request_id=rid, index=index, spacing=1.0)
            msg.header.stamp = self.stamp()
            for k, v in fields.items():
                setattr(msg, k, v)
            return msg

        mutations = {
            "index out of range": lambda: make(self.rng.randint(81, 255)),
            "request id": lambda: make(rid=self.rng.choice([0, 2, UINT32_MAX])),
            "offsets out of range": lambda: make(offset_forward=-128, offset_left=127),
            "bad target": lambda: self._bad_target(make()),
        }
        return self._pick(mutations, lambda: make(self.rng.randint(0, 80)))

    def _bad_target(self, msg: Waypoint) -> Waypoint:
        msg.spacing = self._float()
        msg.target.x, msg.target.y = self._float(), self._float()
        return msg

    def decision_request(self) -> tuple[str, DecisionRequest]:
        def make(rid: int = 1, reason: int = 0, navigable: list[bool] | None = None) -> DecisionRequest:
            msg = DecisionRequest(request_id=rid, reason=reason)
            msg.header.stamp = self.stamp()
            msg.navigable = navigable or [True] * 81
            return msg

        mutations = {
            "reason out of range": lambda: make(reason=self.rng.randint(5, 255)),
            "request id": lambda: make(rid=self.rng.choice([0, UINT32_MAX])),
            "nothing navigable": lambda: make(navigable=[False] * 81),
        }
        return self._pick(mutations, lambda: make(self.rng.randint(1, 1000)))

    def episode_status(self) -> tuple[str, EpisodeStatus]:
        def make(**fields) -> EpisodeStatus:
            msg = EpisodeStatus(episode_id="fuzz/0", max_steps=500)
            msg.header.stamp = self.stamp()
            for k, v in fields.items():
                setattr(msg, k, v)
            return msg

        mutations = {
            "state out of range": lambda: make(state=self.rng.randint(3, 255)),
            "step huge": lambda: make(step=self.rng.choice([UINT32_MAX, 10**6])),
            "episode id": lambda: make(episode_id=self.rng.choice(["", "\u00e9" * 1000, "x" * 100_000, "a/b/../c"])),
            "NaN metrics": lambda: make(distance_to_goal=math.nan, path_length=math.inf, spl=-math.inf),
            "bad actions": lambda: make(actions=bytes([7, 255, 4, 0]) * 100),
        }
        return self._pick(mutations, lambda: make(step=int(self.t) % 500))

    def action(self) -> tuple[str, DiscreteAction]:
        def make(action: int, stamp: Time | None = None) -> DiscreteAction:
            msg = DiscreteAction(action=action)
            msg.header.stamp = stamp or self.stamp()
            return msg

        mutations = {
            "action out of range": lambda: make(self.rng.randint(4, 255), convert.stamp(self.t)),
            "stale stamp": lambda: make(1, convert.stamp(self.t - self.rng.randint(1, 50))),
            "future stamp": lambda: make(1, convert.stamp(self.t + self.rng.uniform(1e-3, 1e9))),
            "odd stamp": lambda: make(1),
        }
        return self._pick(mutations, lambda: make(self.rng.choice([1, 2, 3]), convert.stamp(self.t)))

    def reset_request(self) -> tuple[str, ResetEpisode.Request]:
        R = ResetEpisode.Request
        mutations = {
            "mode out of range": lambda: R(mode=self.rng.randint(3, 255)),
            "unknown split": lambda: R(mode=self.rng.choice([0, 1]), split=self.rng.choice(["nope", "../x", "\x00"])),
            "index out of range": lambda: R(mode=0, split="test_unheard", index=self.rng.choice([10**6, UINT32_MAX])),
            "missing map": lambda: R(mode=2, map_yaml=self.rng.choice(["/nonexistent.yaml", "/dev/null", "/", "x"])),
            "unknown sound": lambda: R(mode=2, sound=self.rng.choice(["nope", "../../etc/passwd", "\u00e9"])),
        }
        return self._pick(mutations, lambda: R(mode=0, split="test_unheard", index=self.rng.randint(0, 5)))

    # -- navigator_node: FindSound goals, cancels, heartbeats -----------------------------------
    def find_sound_goal(self, timeout: float = 0.0) -> tuple[str, FindSound.Goal]:
        """A goal as ``ros2 action send_goal`` sends it. Malformed fields are refused (by the
        navigator or the sim's reset) with a reason; "timeout tiny" starts a real episode that
        times out at once (it is stopped again)."""
        G = FindSound.Goal
        benchmark = dict(mode=0, split="test_unheard")
        mutations = {
            "mode out of range": lambda: G(mode=self.rng.randint(3, 255), split="test_unheard"),
            "unknown split": lambda: G(  # "\x00" is "" on the wire: a random episode, timed out at once
                mode=self.rng.choice([0, 1]), split=self.rng.choice(["nope", "../x", "\x00"]), timeout=1e-300
            ),
            "index out of range": lambda: G(**benchmark, index=self.rng.choice([1000, 10**6, UINT32_MAX])),
            "missing map": lambda: G(mode=2, map_yaml=self.rng.choice(["/nonexistent.yaml", "/dev/null", "/"])),
            "unknown sound": lambda: G(mode=2, sound=self.rng.choice(["nope", "../../etc/passwd", "\u00e9"])),
            "huge strings": lambda: G(mode=0, split="x" * 100_000, sound="\u00e9" * 10_000),
            "timeout NaN or Inf": lambda: G(**benchmark, timeout=self.rng.choice([math.nan, math.inf, -math.inf])),
            "timeout negative": lambda: G(**benchmark, timeout=self.rng.choice([-1.0, -1e300, -1e-300])),
            "timeout tiny": lambda: G(**benchmark, index=self.rng.choice(SAME_SCENE), timeout=1e-300),
        }
        return self._pick(mutations, lambda: G(**benchmark, index=self.rng.choice(SAME_SCENE), timeout=timeout))

    def cancel_request(self) -> tuple[str, CancelGoal.Request]:
        """A cancel of a goal nobody sent (random UUIDs, odd stamps); never the all-zero UUID
        with a stamp, which means "every goal accepted before it" and is a valid cancel."""
        msg = CancelGoal.Request()
        msg.goal_info.goal_id.uuid = [self.rng.randrange(1, 256) for _ in range(16)]
        msg.goal_info.stamp = self.stamp()
        return "unknown goal", msg

    def heartbeat(self) -> tuple[str, Heartbeat]:
        """Heartbeats of no node, of nodes that are not there, and sim_node's counting from 0
        again or from far ahead (the navigator reads a restart of sim_node from them)."""

        def make(**fields) -> Heartbeat:
            msg = Heartbeat(node="/sim_node", state=3, sequence=self.rng.randrange(0, 100))
            msg.header.stamp = self.stamp()
            for k, v in fields.items():
                setattr(msg, k, v)
            return msg

        mutations = {
            "sequence jumps": lambda: make(sequence=self.rng.choice([0, UINT32_MAX, 2**31])),
            "state out of range": lambda: make(state=self.rng.randint(5, 255)),
            "unknown node": lambda: make(node=self.rng.choice(["", "/x" * 5000, "sim_node", "/\u00e9"])),
            "huge message": lambda: make(message="x" * self.rng.choice([10_000, 1_000_000])),
        }
        return self._pick(mutations, make)
