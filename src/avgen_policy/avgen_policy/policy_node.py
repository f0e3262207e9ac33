"""policy_node: the trained agent on ROS 2.

  ros2 run avgen_policy policy_node --ros-args -p checkpoint:=av_gen

AV-WaN / AV-GeN checkpoints: answers each /avgen/decision_request (DecisionRequest) with a
/avgen/waypoint (Waypoint) computed from the audio, odometry, occupancy grid and acoustic map of
the request's stamp - it waits until all four of that stamp have arrived, so it never decides on
stale data. A repeated request (the planner's retry) gets the same answer again; the GRU state
advances once per decision and is reset when /avgen/episode announces a new episode.
AV-NAV checkpoints: publishes /avgen/action (DiscreteAction) for every step (audio + depth).

Episodes: the simulator publishes /avgen/episode at every step (first at an episode's first
step), but messages on different topics arrive in no guaranteed order. Once the node has seen an
/avgen/episode message it decides on a stamp only after the status of that stamp has arrived, so
the GRU state is always reset before the first decision of a new episode, and a new episode
forgets only what is stamped before its start (nothing of the new episode that arrived early is
lost). Without /avgen/episode (a real robot, a bag without it) it decides as soon as the sensor
data of the stamp are in.

The stamp-by-stamp bookkeeping is avgen_perception.sync.DecisionSync (ROS-free, unit-tested).

A lifecycle node: ``configure`` reads the parameters (``--help`` lists them) and loads the
checkpoint, a file or a shipped model name (``av_nav``, ``av_wan``, ``av_gen``), with
``torch.load(weights_only=True)``: a missing or bad checkpoint fails the configuration with the
reason; ``activate`` subscribes.
"""

from __future__ import annotations

import sys

import torch
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import Image

from avgen_msgs.msg import AcousticGrid, BinauralAudio, DecisionRequest, DiscreteAction, EpisodeStatus, Waypoint
from avgen_perception.occupancy import OccupancyMap
from avgen_perception.sync import Decision, DecisionSync, Repeat
from avgen_policy.runner import PolicyRunner
from avgen_ros import convert, qos
from avgen_ros.lifecycle import LifecycleNode, descriptor
from avgen_ros.node import run
from avgen_sim import kernels


class PolicyNode(LifecycleNode):
    def __init__(self, **kwargs) -> None:
        super().__init__("policy_node", **kwargs)
        self.declare_parameter(
            "checkpoint", "av_gen", descriptor("checkpoint file or shipped model name (av_nav, av_wan, av_gen)")
        )
        self.declare_parameter(
            "seed",
            0,
            descriptor(
                "seed of the sampling (AV-NAV samples its actions; a waypoint agent its waypoints at "
                "model.act_temperature > 0)"
            ),
        )
        self.declare_parameter("frame_id", "odom", descriptor("frame of the waypoints' target position (REP-105)"))
        self.declare_parameter(
            "sample_rate", 16000, descriptor("Hz the audio must have; audio at another rate is dropped")
        )
        self.declare_parameter("threads", 1, descriptor("torch CPU threads of the network", low=1, high=256))
        self.declare_parameter("device", "cpu", descriptor("where the network runs: cpu, cuda, cuda:N or auto"))
        self.declare_parameter(
            "keep_s",
            5.0,
            descriptor("seconds of each input kept while a decision waits for the rest", low=0.1),
        )
        self.runner: PolicyRunner | None = None

    # -- lifecycle ----------------------------------------------------------------------------------
    def configure(self) -> None:
        value = self.get_parameter
        self.frame_id = str(value("frame_id").value)
        self.sample_rate = int(value("sample_rate").value)
        threads = int(value("threads").value)
        if threads < 1 or self.sample_rate < 1:
            raise ValueError(f"threads and sample_rate must be positive, got {threads} and {self.sample_rate}")
        torch.set_num_threads(threads)
        checkpoint = str(value("checkpoint").value)
        self.runner = PolicyRunner(checkpoint, int(value("seed").value), str(value("device").value))
        self.sync = DecisionSync(self.runner.waypoints, float(value("keep_s").value))
        kernels.warm_up()  # compiled (or loaded from the cache) now, not in the first callback
        self.decisions = 0
        if self.runner.waypoints:
            self.pub = self.publisher(Waypoint, "/avgen/waypoint", qos.COMMAND)
        else:
            self.pub = self.publisher(DiscreteAction, "/avgen/action", qos.COMMAND)
        self.get_logger().info(f"{self.runner.kind} policy from {checkpoint}")

    def activate(self) -> None:
        self.subscribe(BinauralAudio, "/avgen/audio", self.on_audio, qos.SENSOR)
        self.subscribe(EpisodeStatus, "/avgen/episode", self.on_episode, qos.COMMAND)
        if self.runner.waypoints:
            self.subscribe(Odometry, "/odom", self.on_odom, qos.SENSOR)
            self.subscribe(OccupancyGrid, "/avgen/occupancy", self.on_occupancy, qos.MAP)
            self.subscribe(AcousticGrid, "/avgen/acoustic_map", self.on_acoustic, qos.MAP)
            self.subscribe(DecisionRequest, "/avgen/decision_request", self.on_request, qos.COMMAND)
        else:
            self.subscribe(Image, "/camera/depth/image_raw", self.on_depth, qos.SENSOR)

    def cleanup(self) -> None:
        self.runner = None

    def diagnostic_values(self) -> dict[str, object]:
        return {
            "agent": self.runner.kind,
            "decisions": self.decisions,
            "buffered inputs": sum(len(s) for s in self.sync.streams.values()),
            "request pending": self.sync.pending is not None,
        }

    # -- inputs -----------------------------------------------------------------------------------
    def on_episode(self, msg: EpisodeStatus) -> None:
        reset, ready = self.sync.episode(msg.episode_id, convert.seconds(msg.header.stamp), msg.step)
        if reset:
            self.runner.new_episode(msg.episode_id)
        self.dispatch(ready)

    def _add(self, name: str, stamp, value) -> None:
        self.dispatch(self.sync.add(name, convert.seconds(stamp), value))

    def on_audio(self, msg: BinauralAudio) -> None:
        try:
            audio = convert.msg_to_audio(msg, self.sample_rate, samples=self.sample_rate)  # one step: 1 s
        except ValueError as exc:
            self.warn(f"audio dropped: {exc}")
            return
        self._add("audio", msg.header.stamp, audio)

    def on_odom(self, msg: Odometry) -> None:
        try:
            pose = convert.odom_to_pose(msg)
        except ValueError as exc:
            self.warn(f"odometry dropped: {exc}")
            return
        self._add("odom", msg.header.stamp, pose)

    def on_depth(self, msg: Image) -> None:
        try:
            depth = convert.msg_to_depth(msg, self.runner.config.model.depth_shape)
        except ValueError as exc:
            self.warn(f"depth image dropped: {exc}")
            return
        self._add("depth", msg.header.stamp, depth)

    def on_occupancy(self, msg: OccupancyGrid) -> None:
        # Most steps need no decision: keep the raw grid, build the map only when one is asked for.
        try:
            values = convert.msg_to_occupancy(msg, square=True)
        except ValueError as exc:
            self.warn(f"occupancy grid dropped: {exc}")
            return
        self._add("occupancy", msg.header.stamp, (values, msg.info.resolution, convert.grid_origin(msg)))

    def on_acoustic(self, msg: AcousticGrid) -> None:
        try:
            values = convert.msg_to_acoustic(msg)
        except ValueError as exc:
            self.warn(f"acoustic map dropped: {exc}")
            return
        self._add("acoustic", msg.header.stamp, (values, msg.info.resolution))

    def on_request(self, msg: DecisionRequest) -> None:
        t = convert.seconds(msg.header.stamp)
        retry = self.sync.is_pending(msg.request_id, t)
        self.dispatch(self.sync.request(msg.request_id, t, msg))
        missing = self.sync.waiting_for() if retry else []
        if missing:
            waiting = ", ".join(missing)
            self.warn(f"decision request {msg.request_id} at t={t:.3f} asked again: still waiting for {waiting}")

    # -- deciding ---------------------------------------------------------------------------------
    def dispatch(self, ready: list[Decision | Repeat]) -> None:
        for item in ready:
            if isinstance(item, Repeat):
                self.pub.publish(item.answer)
                continue
            answer = self._waypoint(item) if self.runner.waypoints else self._action(item)
            if answer is not None:
                self.decisions += 1
                self.sync.answered(item, answer)
                self.pub.publish(answer)

    def _waypoint(self, decision: Decision) -> Waypoint | None:
        inputs, req = decision.inputs, decision.request
        pose = inputs["odom"]
        values, resolution = inputs["acoustic"]
        try:
            occupancy = OccupancyMap.from_grid_values(*inputs["occupancy"])
        except ValueError as exc:
            self.warn(f"occupancy grid dropped: {exc}")
            self.sync.drop("occupancy", decision.stamp)
            return None
        obs = self.runner.observation(inputs["audio"], pose, occupancy, values, resolution, req.navigable)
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
        return msg

    def _action(self, decision: Decision) -> DiscreteAction:
        obs = self.runner.observation(decision.inputs["audio"], None, depth=decision.inputs["depth"])
        d = self.runner.decide(obs, None)
        msg = DiscreteAction(action=d.index)
        msg.header.stamp, msg.header.frame_id = convert.stamp(decision.stamp), "base_link"
        return msg


def main(argv: list[str] | None = None) -> int:
    return run(PolicyNode, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main())
