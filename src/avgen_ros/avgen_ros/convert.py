"""Message <-> NumPy conversions (REP-103 / REP-105 / REP-118), one implementation for all nodes.

Each ``msg_to_*`` function validates and raises :class:`~avgen_common.errors.MessageError` (an
AvgenError and a ValueError) with a sentence a user can act on; nodes turn it into a rate-limited
warning and drop the message. Whatever arrives on the wire - wrong lengths, encodings, NaN / Inf,
huge arrays - is refused this way, never with another exception (tests/test_fuzz_messages.py).
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import Marker

from avgen_common.errors import MessageError
from avgen_msgs.msg import AcousticGrid, BinauralAudio

# Bounds on what a message may carry: far above any real sensor or map of this stack, low enough
# that a malformed or hostile message cannot make a node allocate gigabytes.
MAX_GRID_CELLS = 4096 * 4096  # an occupancy or acoustic grid (400 x 400 in this stack)
MAX_AUDIO_SAMPLES = 60 * 48000  # per channel: a minute at 48 kHz (one step is 1 s at 16 kHz)
MAX_AMPLITUDE = 1e4  # audio samples, in full scale (1.0): beyond it the intensity map overflows float32
MAX_POSITION = 1e6  # m: odometry beyond 1000 km is a broken sensor, not a robot


TIME_MIN, TIME_MAX = -(2**31), 2**31 - 1  # builtin_interfaces/Time.sec is an int32


def stamp(seconds: float) -> Time:
    """A Time of ``seconds``, clamped to the range of Time (a stamp far in the future that a
    message carried, or its nanoseconds beyond one second, must not make the answer unsendable)."""
    if not seconds < TIME_MAX + 1:  # NaN too
        return Time(sec=TIME_MAX, nanosec=999_999_999)
    if seconds < TIME_MIN:
        return Time(sec=TIME_MIN, nanosec=0)
    sec = math.floor(seconds)
    return Time(sec=int(sec), nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def seconds(t: Time) -> float:
    return t.sec + t.nanosec * 1e-9


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def quaternion_yaw(q: Quaternion) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def _array(typecode: str, values: np.ndarray) -> array.array:
    """A numeric sequence field's value: rclpy takes an array.array as is, but checks a NumPy
    array element by element (measured: 27 ms for a 400 x 400 occupancy grid, 0.13 ms this way)."""
    return array.array(typecode, np.ascontiguousarray(values).tobytes())


# -- depth ---------------------------------------------------------------------------------------
def depth_to_msg(depth: np.ndarray, time: Time, frame_id: str) -> Image:
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    msg = Image(height=depth.shape[0], width=depth.shape[1], encoding="32FC1", is_bigendian=0, step=depth.shape[1] * 4)
    msg.header.stamp, msg.header.frame_id = time, frame_id
    msg.data = depth.tobytes()
    return msg


def msg_to_depth(msg: Image, expected: tuple[int, int] | None = None) -> np.ndarray:
    """REP-118 depth image -> (H, W) float32 metres. 32FC1 as is; 16UC1 millimetres (0 -> NaN)."""
    if expected is not None and (msg.height, msg.width) != tuple(expected):
        raise MessageError(f"depth image is {msg.width}x{msg.height}, expected {expected[1]}x{expected[0]}")
    if msg.encoding == "32FC1":
        dtype, scale = np.dtype("<f4" if not msg.is_bigendian else ">f4"), 1.0
    elif msg.encoding == "16UC1":
        dtype, scale = np.dtype("<u2" if not msg.is_bigendian else ">u2"), 1e-3
    else:
        raise MessageError(f"depth encoding '{msg.encoding}' is not supported (32FC1 metres or 16UC1 millimetres)")
    row = msg.width * dtype.itemsize
    if msg.height * msg.width > MAX_GRID_CELLS or msg.height * msg.width == 0:
        raise MessageError(f"depth image is {msg.width}x{msg.height}: empty or too large")
    if msg.step < row:
        raise MessageError(f"depth image step is {msg.step} bytes, shorter than a row of {msg.encoding} ({row} bytes)")
    if len(msg.data) < msg.step * msg.height:
        raise MessageError(
            f"depth image data is {len(msg.data)} bytes, expected {msg.step * msg.height} "
            f"(step {msg.step}, height {msg.height})"
        )
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8)[: msg.step * msg.height].reshape(msg.height, msg.step)
    depth = raw[:, :row].copy().view(dtype).reshape(msg.height, msg.width).astype(np.float32)
    if msg.encoding == "16UC1":
        depth = np.where(depth == 0, np.nan, depth * scale).astype(np.float32)
    return depth


def camera_info(camera, time: Time, frame_id: str) -> CameraInfo:
    k = camera.intrinsics()
    msg = CameraInfo(height=camera.height, width=camera.width, distortion_model="plumb_bob")
    msg.header.stamp, msg.header.frame_id = time, frame_id
    msg.d = [0.0] * 5
    msg.k = k.ravel().tolist()
    msg.r = np.eye(3).ravel().tolist()
    msg.p = np.hstack([k, np.zeros((3, 1))]).ravel().tolist()
    return msg


# -- audio ---------------------------------------------------------------------------------------
def audio_to_msg(audio: np.ndarray, sample_rate: int, time: Time, frame_id: str) -> BinauralAudio:
    audio = np.ascontiguousarray(audio, dtype=np.float32)
    msg = BinauralAudio(sample_rate=int(sample_rate), channels=audio.shape[0], samples_per_channel=audio.shape[1])
    msg.header.stamp, msg.header.frame_id = time, frame_id
    msg.data = _array("f", audio)
    return msg


def msg_to_audio(msg: BinauralAudio, sample_rate: int | None = None, samples: int | None = None) -> np.ndarray:
    """BinauralAudio -> (2, N) float32; MessageError for the wrong channel count, rate or length
    (``samples``: the N a consumer needs, e.g. one step's for the policy's spectrogram), an empty
    or huge block, NaN or Inf samples."""
    if msg.channels != 2:
        raise MessageError(f"audio has {msg.channels} channels, expected 2 (binaural: left, right)")
    if sample_rate is not None and msg.sample_rate != sample_rate:
        raise MessageError(f"audio sample rate is {msg.sample_rate} Hz, expected {sample_rate} Hz")
    if samples is not None and msg.samples_per_channel != samples:
        raise MessageError(f"audio has {msg.samples_per_channel} samples per channel, expected {samples}")
    if not 0 < msg.samples_per_channel <= MAX_AUDIO_SAMPLES:
        raise MessageError(f"audio has {msg.samples_per_channel} samples per channel, expected 1..{MAX_AUDIO_SAMPLES}")
    data = np.asarray(msg.data, dtype=np.float32)
    if data.size != msg.channels * msg.samples_per_channel:
        raise MessageError(
            f"audio has {data.size} samples, expected channels x samples_per_channel = "
            f"{msg.channels * msg.samples_per_channel}"
        )
    audio = data.reshape(msg.channels, msg.samples_per_channel)
    if not np.isfinite(audio).all():
        raise MessageError("audio contains NaN or Inf samples")
    if np.abs(audio).max() > MAX_AMPLITUDE:
        raise MessageError(f"audio samples exceed {MAX_AMPLITUDE:g} x full scale: not a recording")
    return audio


# -- odometry ------------------------------------------------------------------------------------
def pose_to_odom(pose: np.ndarray, time: Time, frame_id: str = "odom", child: str = "base_link") -> Odometry:
    msg = Odometry()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = time, frame_id, child
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose[0]), float(pose[1])
    msg.pose.pose.orientation = yaw_quaternion(float(pose[2]))
    return msg


def odom_to_pose(msg: Odometry) -> np.ndarray:
    p = msg.pose.pose
    pose = np.array([p.position.x, p.position.y, quaternion_yaw(p.orientation)])
    if not np.isfinite(pose).all():
        raise MessageError("odometry pose contains NaN or Inf")
    if np.abs(pose[:2]).max() > MAX_POSITION:
        raise MessageError(f"odometry position is more than {MAX_POSITION:.0e} m from the odom origin")
    return pose


def stamped_pose(msg: Odometry, warn: Callable[[str], None]) -> tuple[float, np.ndarray] | None:
    """(stamp [s], pose) of an odometry message, or None after a warning when it is unusable: the
    odometry handler of every node that fuses poses (a bad message must not stop the node)."""
    try:
        return seconds(msg.header.stamp), odom_to_pose(msg)
    except MessageError as exc:
        warn(f"odometry dropped: {exc}")
        return None


# -- grids ---------------------------------------------------------------------------------------
def occupancy_to_msg(
    values: np.ndarray, resolution: float, origin: tuple[float, float], time: Time, frame_id: str = "odom"
) -> OccupancyGrid:
    """int8 grid [row = y, col = x] (0..100, -1 unknown) -> OccupancyGrid (row-major from origin)."""
    msg = OccupancyGrid()
    msg.header.stamp, msg.header.frame_id = time, frame_id
    msg.info.map_load_time = time
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = int(values.shape[0]), int(values.shape[1])
    msg.info.origin.position.x, msg.info.origin.position.y = float(origin[0]), float(origin[1])
    msg.info.origin.orientation.w = 1.0
    msg.data = _array("b", np.asarray(values, dtype=np.int8))
    return msg


def _check_grid(msg, what: str, square: bool) -> None:
    w, h = msg.info.width, msg.info.height
    if w * h > MAX_GRID_CELLS:
        raise MessageError(f"{what} is {w} x {h} cells, more than {MAX_GRID_CELLS}")
    if len(msg.data) != w * h:
        raise MessageError(f"{what} has {len(msg.data)} cells, expected width x height = {w * h}")
    if square and (w != h or w == 0):
        raise MessageError(f"{what} is {w} x {h} cells, expected a square grid")
    if not (math.isfinite(msg.info.resolution) and msg.info.resolution > 0):
        raise MessageError(f"{what} resolution is {msg.info.resolution} m, expected a positive number")


def msg_to_occupancy(msg: OccupancyGrid, square: bool = False) -> np.ndarray:
    """OccupancyGrid -> int8 (height, width) [row = y, col = x]; MessageError for a size that is
    not the data's (or not square, with ``square``), a bad resolution or values outside -1..100."""
    _check_grid(msg, "occupancy grid", square)
    values = np.frombuffer(msg.data, dtype=np.int8) if isinstance(msg.data, array.array) else np.asarray(msg.data)
    values = values.astype(np.int8, copy=False).reshape(msg.info.height, msg.info.width)
    if values.size and (values.min() < -1 or values.max() > 100):
        raise MessageError("occupancy grid values must be -1 (unknown) or 0..100")
    return values


def grid_origin(msg) -> tuple[float, float]:
    """(x, y) of a grid message's origin (the corner of cell (0, 0))."""
    return (msg.info.origin.position.x, msg.info.origin.position.y)


def acoustic_to_msg(
    values: np.ndarray, resolution: float, origin: tuple[float, float], time: Time, frame_id: str = "odom"
) -> AcousticGrid:
    msg = AcousticGrid()
    msg.header.stamp, msg.header.frame_id = time, frame_id
    msg.info.map_load_time = time
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = int(values.shape[0]), int(values.shape[1])
    msg.info.origin.position.x, msg.info.origin.position.y = float(origin[0]), float(origin[1])
    msg.info.origin.orientation.w = 1.0
    msg.data = _array("f", np.asarray(values, dtype=np.float32))
    return msg


def msg_to_acoustic(msg: AcousticGrid) -> np.ndarray:
    """AcousticGrid -> float32 (n, n); MessageError unless square with an odd side (centred on the
    odom origin, as the acoustic map), a positive resolution and intensities that are NaN
    (never visited) or finite and at least 0."""
    _check_grid(msg, "acoustic grid", square=True)
    if msg.info.width % 2 == 0:
        raise MessageError(f"acoustic grid is {msg.info.width} cells wide, expected an odd side")
    values = np.asarray(msg.data, dtype=np.float32).reshape(msg.info.height, msg.info.width)
    known = values[~np.isnan(values)]
    if not (np.isfinite(known).all() and (known >= 0).all()):
        raise MessageError("acoustic grid intensities must be NaN (never visited) or finite and at least 0")
    return values


def path_msg(points, time: Time, frame_id: str) -> Path:
    """nav_msgs/Path through (x, y) points, orientation left identity (RViz draws a line)."""
    path = Path()
    path.header.stamp, path.header.frame_id = time, frame_id
    for x, y in points:
        ps = PoseStamped()
        ps.header = path.header
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation.w = 1.0
        path.poses.append(ps)
    return path


class GrowingPath:
    """A nav_msgs/Path that only grows (a trajectory): each step adds messages for its new points
    only. Building every PoseStamped again each step cost 6.6 ms of the sim node's 8 ms per step
    at 170 poses (measured); each pose keeps the stamp of the step that added it."""

    def __init__(self) -> None:
        self.msg = Path()

    def __len__(self) -> int:
        return len(self.msg.poses)

    def extend(self, points, time: Time, frame_id: str) -> Path:
        """Append (x, y) ``points``; the path's header gets ``time``. Returns the message."""
        self.msg.header.stamp, self.msg.header.frame_id = time, frame_id
        for x, y in points:
            ps = PoseStamped()
            ps.header.stamp, ps.header.frame_id = time, frame_id
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.orientation.w = 1.0
            self.msg.poses.append(ps)
        return self.msg


def marker(
    ns: str,
    marker_id: int,
    kind: int,
    xy,
    yaw: float,
    scale: tuple[float, float, float],
    rgb: tuple[float, float, float],
    time: Time,
    frame_id: str,
    z: float = 0.5,
) -> Marker:
    """One visualization_msgs/Marker (ADD) at (x, y, z) with heading ``yaw``."""
    m = Marker(ns=ns, id=marker_id, type=kind, action=Marker.ADD)
    m.header.stamp, m.header.frame_id = time, frame_id
    m.pose.position.x, m.pose.position.y, m.pose.position.z = float(xy[0]), float(xy[1]), z
    m.pose.orientation = yaw_quaternion(float(yaw))
    m.scale.x, m.scale.y, m.scale.z = scale
    m.color.r, m.color.g, m.color.b, m.color.a = (*rgb, 0.9)
    return m


_TYPESTORE = None


def warm_up_cdr() -> None:
    """Load rosbags' type store and build its OccupancyGrid serialiser now (about 1 s on an idle
    core, many more on a loaded one): a node calls this when it is configured, so its first
    published map does not stall its executor."""
    occupancy_to_cdr(np.zeros((1, 1), dtype=np.int8), 1.0, (0.0, 0.0), Time())


def occupancy_to_cdr(
    values: np.ndarray, resolution: float, origin: tuple[float, float], time: Time, frame_id: str = "odom"
) -> bytes:
    """The serialised OccupancyGrid of :func:`occupancy_to_msg` (same CDR, zeroed alignment
    padding), built with rosbags' NumPy CDR serialiser: rclpy serialises int8 sequences element by
    element (measured 3.7 ms for 400 x 400 cells against 0.5 ms here). Publishers take the bytes
    as they are."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    t = _TYPESTORE.types
    stamp = t["builtin_interfaces/msg/Time"](sec=int(time.sec), nanosec=int(time.nanosec))
    grid = np.ascontiguousarray(values, dtype=np.int8)
    msg = t["nav_msgs/msg/OccupancyGrid"](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id),
        info=t["nav_msgs/msg/MapMetaData"](
            map_load_time=stamp,
            resolution=float(np.float32(resolution)),
            width=int(grid.shape[1]),
            height=int(grid.shape[0]),
            origin=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=float(origin[0]), y=float(origin[1]), z=0.0),
                orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        ),
        data=grid.ravel(),
    )
    return bytes(_TYPESTORE.serialize_cdr(msg, "nav_msgs/msg/OccupancyGrid"))
