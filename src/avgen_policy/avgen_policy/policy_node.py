"""policy_node: the trained agent on ROS 2.

  ros2 run avgen_policy policy_node --ros-args -p checkpoint:=av_gen

AV-WaN / AV-GeN checkpoints: answers each /avgen/decision_request (DecisionRequest) with a
/avgen/waypoint (Waypoint) computed from the audio, odometry, occupancy grid and acoustic map of
the request's stamp - it waits until all four of that stamp have arrived, so it never decides on
stale data. A repeated request (the planner's retry) gets the same answer again; the GRU state
advances once per decision and is reset when /avgen/episode announces a new episode.
AV-NAV checkpoints: publishes /avgen/action (DiscreteAction) for every step (audio + depth).

Episodes: the simulator publishes /avgen/episode first at every step, but messages on different
topics arrive in no guaranteed order. Once the node has seen an /avgen/episode message it decides
on a stamp only after the status of that stamp has arrived, so the GRU state is always reset
before the first decision of a new episode, and a new episode forgets only what is stamped before
its start (nothing of the new episode that arrived early is lost). Without /avgen/episode (a real
robot, a bag without it) it decides as soon as the sensor data of the stamp are in.

``checkpoint`` is a file or a shipped model name (``av_nav``, ``av_wan``, ``av_gen``); it is
loaded with ``torch.load(weights_only=True)``. ``device`` (cpu, cuda, cuda:N or auto) is where the network
runs.
"""

from __future__ import annotations

import sys

import torch
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.node import Node
from sensor_msgs.msg import Image

from avgen_msgs.msg import AcousticGrid, BinauralAudio, DecisionRequest, DiscreteAction, EpisodeStatus, Waypoint
from avgen_perception.occupancy import OccupancyMap
from avgen_perception.sync import EpisodeGate
from avgen_policy.runner import PolicyRunner
from avgen_ros import convert, qos
from avgen_ros.node import RateLimitedWarnings, cli_help, run

KEEP_S = 5.0  # seconds of messages kept per stream


class PolicyNode(Node):
    def __init__(self) -> None:
        super().__init__("policy_node")
        self.warn = RateLimitedWarnings(self)
        checkpoint = self.declare_parameter("checkpoint", "av_gen").value
        seed = self.declare_parameter("seed", 0).value
        self.frame_id = self.declare_parameter("frame_id", "odom").value
        self.sample_rate = int(self.declare_parameter("sample_rate", 16000).value)
        torch.set_num_threads(int(self.declare_parameter("threads", 1).value))
        device = self.declare_parameter("device", "cpu").value  # cpu | cuda | cuda:N | auto
        self.runner = PolicyRunner(checkpoint, seed, device)
        self.streams: dict[str, dict[float, object]] = {
            "audio": {},
            "odom": {},
            "occupancy": {},
            "acoustic": {},
            "depth": {},
        }
        self.gate = EpisodeGate()
        self.pending: DecisionRequest | None = None
        self.answers: dict[tuple[int, float], Waypoint] = {}  # (request id, stamp) -> answer
        self.actions: dict[float, DiscreteAction] = {}
        self.create_subscription(BinauralAudio, "/avgen/audio", self.on_audio, qos.SENSOR)
        self.create_subscription(Odometry, "/odom", self.on_odom, qos.SENSOR)
        self.create_subscription(EpisodeStatus, "/avgen/episode", self.on_episode, qos.COMMAND)
        if self.runner.waypoints:
            self.create_subscription(OccupancyGrid, "/avgen/occupancy", self.on_occupancy, qos.MAP)
            self.create_subscription(AcousticGrid, "/avgen/acoustic_map", self.on_acoustic, qos.MAP)
            self.create_subscription(DecisionRequest, "/avgen/decision_request", self.on_request, qos.COMMAND)
            self.pub = self.create_publisher(Waypoint, "/avgen/waypoint", qos.COMMAND)
        else:
            self.create_subscription(Image, "/camera/depth/image_raw", self.on_depth, qos.SENSOR)
            self.pub = self.create_publisher(DiscreteAction, "/avgen/action", qos.COMMAND)
        self.get_logger().info(f"{self.runner.kind} policy from {checkpoint}")

    # -- inputs -----------------------------------------------------------------------------------
    def _keep(self, name: str, stamp, value) -> None:
        t = convert.seconds(stamp)
        stream = self.streams[name]
        again = t in stream
        stream[t] = value
        for old in [k for k in stream if k < t - KEEP_S]:
            del stream[old]
        if self.runner.waypoints:
            self._decide_waypoint()
        elif name in ("audio", "depth"):
            self._decide_action(t, again)

    def on_episode(self, msg: EpisodeStatus) -> None:
        t = convert.seconds(msg.header.stamp)
        start = self.gate.status(msg.episode_id, t, msg.step)
        if start is not None:  # a new episode: forget only what is stamped before its start
            self.runner.new_episode(msg.episode_id)
            gone = self.gate.before_start
            if self.pending is not None and gone(convert.seconds(self.pending.header.stamp)):
                self.pending = None
            self.answers = {k: v for k, v in self.answers.items() if not gone(k[1])}
            self.actions = {k: v for k, v in self.actions.items() if not gone(k)}
            for stream in self.streams.values():
                for stamp in [k for k in stream if gone(k)]:
                    del stream[stamp]
        if self.runner.waypoints:  # a decision may have waited for this status
            self._decide_waypoint()
        else:
            self._decide_action(t, False)

    def on_audio(self, msg: BinauralAudio) -> None:
        try:
            self._keep("audio", msg.header.stamp, convert.msg_to_audio(msg, self.sample_rate))
        except ValueError as exc:
            self.warn(f"audio dropped: {exc}")

    def on_odom(self, msg: Odometry) -> None:
        try:
            self._keep("odom", msg.header.stamp, convert.odom_to_pose(msg))
        except ValueError as exc:
            self.warn(f"odometry dropped: {exc}")

    def on_depth(self, msg: Image) -> None:
        try:
            self._keep("depth", msg.header.stamp, convert.msg_to_depth(msg, self.runner.config.model.depth_shape))
        except ValueError as exc:
            self.warn(f"depth image dropped: {exc}")

    def on_occupancy(self, msg: OccupancyGrid) -> None:
        # Most steps need no decision: keep the raw grid, build the map only when one is asked for.
        if msg.info.width != msg.info.height or len(msg.data) != msg.info.width * msg.info.height:
            self.warn(f"occupancy grid dropped: {msg.info.width} x {msg.info.height} cells, expected a square grid")
            return
        raw = (
            convert.msg_to_occupancy(msg),
            msg.info.resolution,
            (msg.info.origin.position.x, msg.info.origin.position.y),
        )
        self._keep("occupancy", msg.header.stamp, raw)

    def on_acoustic(self, msg: AcousticGrid) -> None:
        self._keep("acoustic", msg.header.stamp, (convert.msg_to_acoustic(msg), msg.info.resolution))

    def on_request(self, msg: DecisionRequest) -> None:
        answered = self.answers.get((msg.request_id, convert.seconds(msg.header.stamp)))
        if answered is not None:  # a retry: the answer was lost, not the decision to make
            self.pub.publish(answered)
            return
        self.pending = msg
        self._decide_waypoint()

    # -- deciding ---------------------------------------------------------------------------------
    def _decide_waypoint(self) -> None:
        req = self.pending
        if req is None:
            return
        t = convert.seconds(req.header.stamp)
        s = self.streams
        if not all(t in s[k] for k in ("audio", "odom", "occupancy", "acoustic")) or not self.gate.known(t):
            return  # not everything of that step has arrived yet
        pose = s["odom"][t]
        values, resolution = s["acoustic"][t]
        try:
            occupancy = OccupancyMap.from_grid_values(*s["occupancy"][t])
        except ValueError as exc:
            self.warn(f"occupancy grid dropped: {exc}")
            del s["occupancy"][t]
            return
        obs = self.runner.observation(s["audio"][t], pose, occupancy, values, resolution, req.navigable)
        d = self.runner.decide(obs, pose)
        msg = Waypoint(
            request_id=req.request_id,
            index=d.index,
            offset_forward=d.offset[0],
            offset_left=d.offset[1],
            spacing=float(self.runner.config.env.grid_size),
            stop=d.stop,
        )
        msg.header.stamp, msg.header.frame_id = req.header.stamp, self.frame_id
        msg.target.x, msg.target.y = float(d.target[0]), float(d.target[1])
        self.answers[(req.request_id, t)] = msg
        for key in [k for k in self.answers if k[1] < t - KEEP_S]:
            del self.answers[key]
        self.pending = None
        self.pub.publish(msg)

    def _decide_action(self, t: float, again: bool) -> None:
        s = self.streams
        if t in self.actions:
            if again:  # the sim published this step again: the action was lost
                self.pub.publish(self.actions[t])
            return
        if t not in s["audio"] or t not in s["depth"] or not self.gate.known(t):
            return
        obs = self.runner.observation(s["audio"][t], None, depth=s["depth"][t])
        d = self.runner.decide(obs, None)
        msg = DiscreteAction(action=d.index)
        msg.header.stamp, msg.header.frame_id = convert.stamp(t), "base_link"
        self.actions = {t: msg}
        self.pub.publish(msg)


def main(argv: list[str] | None = None) -> int:
    if cli_help(argv, __doc__):
        return 0
    return run(PolicyNode, argv)


if __name__ == "__main__":
    sys.exit(main())
