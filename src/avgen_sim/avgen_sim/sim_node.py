"""sim_node: the simulator on ROS 2 - sensors out, actions in, one step = one second of audio.

  ros2 run avgen_sim sim_node --ros-args \\
      --params-file $(ros2 pkg prefix --share avgen_bringup)/config/sim_node.yaml

Publishes, all stamped with the sim time of step k (k seconds): /clock, /avgen/audio
(BinauralAudio), /camera/depth/image_raw (32FC1 metres, REP-118) + /camera/depth/camera_info,
/odom (odom -> base_link; the episode's start pose is the odom origin), /avgen/episode
(EpisodeStatus), and for RViz / Foxglove (fixed frame ``odom``): /avgen/scene_map (the scene's
floor plan, transient local), /avgen/markers (agent, goal) and /avgen/trajectory (Path).
Subscribes /avgen/action (DiscreteAction): applied only when its stamp is the current step's.
Serves /avgen/reset_episode (ResetEpisode) and /avgen/stop_episode (std_srvs/Trigger: aborts
the running episode, reason "aborted: stopped"). If no valid action arrives within
``republish_after`` seconds (wall clock), the current step is published again, so a lost
message never stalls the loop; an ended episode's last status is published again the same way,
``FINAL_REPEATS`` times, so a navigator that missed it still learns how the episode ended.

A lifecycle node (avgen_ros.lifecycle): ``configure`` builds the scene library, sound bank and
renderer and checks ``start_episode``; ``activate`` starts the action subscription, the reset
service and the republish timer (and ``start_episode``). Parameters (``--help`` lists them;
defaults in config/sim_node.yaml of avgen_bringup): ``sim.max_steps``, ``republish_after`` and
``visuals_period`` can be changed while it runs (``ros2 param set``; max_steps from the next
episode on), the others are read when it is configured.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from avgen_msgs.msg import BinauralAudio, DiscreteAction, EpisodeStatus
from avgen_msgs.srv import ResetEpisode
from avgen_ros import convert, qos
from avgen_ros.lifecycle import SUCCESS, LifecycleNode, descriptor
from avgen_ros.node import run
from avgen_ros.params import declare_config, read_config, startup_only, watch_config, watch_parameter
from avgen_sim import kernels
from avgen_sim.errors import AvgenError
from avgen_sim.simloop import MODES, SimConfig, SimulationLoop
from avgen_sim.visual import points_in_odom, scene_grid_in_odom

MODE_NAMES = {v: k for k, v in MODES.items()}
FINAL_REPEATS = 3  # times an ended episode's last status is published again, republish_after s apart


class SimNode(LifecycleNode):
    def __init__(self, **kwargs) -> None:
        super().__init__("sim_node", **kwargs)
        declare_config(self, SimConfig, "sim", read=False)
        self.republish_after = self.declare_parameter(
            "republish_after",
            1.0,
            descriptor("wall seconds without a valid action before the current step is published again", low=0.001),
        ).value
        self.camera_frame = self.declare_parameter(
            "camera_frame", "camera_depth_optical_frame", descriptor("frame_id of the depth image (REP-103 optical)")
        ).value
        self.base_frame = self.declare_parameter("base_frame", "base_link", descriptor("the robot's frame")).value
        self.odom_frame = self.declare_parameter(
            "odom_frame", "odom", descriptor("odometry frame (REP-105); the episode's start pose is its origin")
        ).value
        self.start_episode = self.declare_parameter(
            "start_episode", "", descriptor('an episode to start once active, e.g. "test_unheard/0" ("": none)')
        ).value
        # Markers and trajectory are for people (RViz, Foxglove): at most every visuals_period s of
        # wall clock, and always at an episode's first and last step; they cost the loop ~1 ms a step.
        self.visuals_period = float(
            self.declare_parameter(
                "visuals_period",
                0.1,
                descriptor("wall seconds between two updates of /avgen/markers and /avgen/trajectory", low=0.0),
            ).value
        )
        self.sim: SimulationLoop | None = None
        watch_config(self, "sim", self.sim_config, self.on_sim_config)
        watch_parameter(
            self,
            "republish_after",
            lambda v: setattr(self, "republish_after", float(v)),
            lambda v: None if v > 0 else f"must be positive, got {v}",
        )
        watch_parameter(
            self,
            "visuals_period",
            lambda v: setattr(self, "visuals_period", float(v)),
            lambda v: None if v >= 0 else f"must be at least 0, got {v}",
        )
        fixed = [f"sim.{f}" for f in SimConfig.STARTUP_ONLY]
        startup_only(self, [*fixed, "camera_frame", "base_frame", "odom_frame", "start_episode"])

    def sim_config(self) -> SimConfig:
        return self.sim.config if self.sim is not None else read_config(self, SimConfig, "sim")

    # -- lifecycle ----------------------------------------------------------------------------------
    def configure(self) -> None:
        self.sim = SimulationLoop(read_config(self, SimConfig, "sim"))
        kernels.warm_up()  # compiled (or loaded from the cache) now, not in the first callback
        self.pub_clock = self.publisher(ClockMsg, "/clock", qos.CLOCK)
        self.pub_audio = self.publisher(BinauralAudio, "/avgen/audio", qos.SENSOR)
        self.pub_depth = self.publisher(Image, "/camera/depth/image_raw", qos.SENSOR)
        self.pub_info = self.publisher(CameraInfo, "/camera/depth/camera_info", qos.SENSOR)
        self.pub_odom = self.publisher(Odometry, "/odom", qos.SENSOR)
        self.pub_status = self.publisher(EpisodeStatus, "/avgen/episode", qos.COMMAND)
        self.pub_map = self.publisher(OccupancyGrid, "/avgen/scene_map", qos.MAP)
        self.pub_markers = self.publisher(MarkerArray, "/avgen/markers", qos.COMMAND)
        self.pub_traj = self.publisher(Path, "/avgen/trajectory", qos.COMMAND)
        self.last_publish = time.monotonic()
        self.republished = 0
        self.final_repeats = FINAL_REPEATS  # no episode has ended yet: nothing to repeat
        self.traj = convert.GrowingPath()  # /avgen/trajectory of the current episode
        self.last_visuals = float("-inf")
        self.first_episode = None  # start_episode, checked now: a bad one fails the configuration
        if self.start_episode:
            split, _, index = self.start_episode.partition("/")
            if not index.isdigit():
                raise AvgenError(f'start_episode: expected "SPLIT/INDEX", got "{self.start_episode}"')
            self.first_episode = self.sim.episode_for("benchmark", split, int(index))

    def activate(self) -> None:
        self.subscribe(DiscreteAction, "/avgen/action", self.on_action, qos.COMMAND)
        self.service(ResetEpisode, "/avgen/reset_episode", self.on_reset)
        self.service(Trigger, "/avgen/stop_episode", self.on_stop)
        self.timer(0.05, self.on_timer)
        self.last_publish = time.monotonic()

    def on_activate(self, state):
        ret = super().on_activate(state)
        if ret == SUCCESS and self.first_episode is not None:  # publishers are enabled only now
            self.start(self.first_episode)
            self.first_episode = None
        return ret

    def cleanup(self) -> None:
        self.sim = None

    def diagnostic_values(self) -> dict[str, object]:
        st = self.sim.status
        values = {"episode": st.episode_id or "(none)", "step": st.step, "steps republished": self.republished}
        if self.sim.env is not None:  # built with the first episode
            c = self.sim.env.depth_cache_stats
            values["depth cache"] = f"{c['hits']} hits, {c['misses']} misses, capacity {c['capacity']}"
        return values

    def on_sim_config(self, config: SimConfig) -> None:
        if self.sim is None:  # not configured: configure reads the parameters
            return
        self.sim.configure(config)
        self.get_logger().info(f"sim parameters changed (from the next episode): max_steps {config.max_steps}")

    # -- episodes ---------------------------------------------------------------------------------
    def start(self, episode) -> None:
        obs = self.sim.reset(episode)
        self.final_repeats = 0
        self.traj = convert.GrowingPath()
        self.publish_scene()
        self.publish(obs)
        self.get_logger().info(
            f"episode {episode.episode_id}: {episode.scene_id}, sound {episode.sound_id}, "
            f"geodesic {episode.geodesic:.0f} m"
        )

    def on_reset(self, request: ResetEpisode.Request, response: ResetEpisode.Response):
        try:
            mode = MODE_NAMES.get(request.mode)
            if mode is None:
                raise AvgenError(f"unknown mode {request.mode} (0 benchmark, 1 random, 2 custom)")
            if self.sim.running:
                self.sim.abort("reset requested")
                self.publish_status()
            episode = self.sim.episode_for(
                mode, request.split, request.index, request.seed, request.map_yaml, request.sound
            )
            self.start(episode)
        except AvgenError as exc:
            response.success, response.message = False, str(exc)
            self.warn(f"reset refused: {exc}")
            return response
        response.success, response.message = True, "started"
        response.episode_id, response.max_steps = self.sim.status.episode_id, self.sim.status.max_steps
        return response

    def on_stop(self, request: Trigger.Request, response: Trigger.Response):
        """Abort the running episode (a canceled FindSound goal): it ends as failed, "aborted: stopped"."""
        if not self.sim.running:
            response.success, response.message = False, "no episode is running"
            return response
        self.sim.abort("stopped")
        self.publish_status()
        self.publish_visuals(convert.stamp(self.sim.stamp))
        response.success, response.message = True, f"episode {self.sim.status.episode_id} stopped"
        self.get_logger().info(response.message)
        return response

    # -- stepping ---------------------------------------------------------------------------------
    def on_action(self, msg: DiscreteAction) -> None:
        if not self.sim.running:
            return
        stamp = convert.seconds(msg.header.stamp)
        try:
            obs = self.sim.act(msg.action, stamp)
        except AvgenError as exc:
            self.warn(f"action dropped: {exc}")
            return
        if obs is None:
            self.get_logger().debug(f"stale action for t={stamp} ignored (now t={self.sim.stamp})")
            return
        self.publish(obs)

    def on_timer(self) -> None:
        if self.sim.running and time.monotonic() - self.last_publish > self.republish_after:
            self.republished += 1
            self.warn(f"no action for step {self.sim.status.step} within {self.republish_after} s: publishing it again")
            self.publish(self.sim.observation)
        elif (
            not self.sim.running
            and self.final_repeats < FINAL_REPEATS
            and time.monotonic() - self.last_publish > self.republish_after
        ):
            self.final_repeats += 1
            self.publish_status()
            self.last_publish = time.monotonic()

    # -- publishing -------------------------------------------------------------------------------
    def publish(self, obs) -> None:
        t = convert.stamp(obs.stamp)
        # What the loop waits on goes first: the data, then the status (the planner and policy wait
        # on it), then /clock and camera info; a new or ended episode's status comes before all.
        news = self.sim.status.step == 0 or not self.sim.running
        if news:
            self.pub_clock.publish(ClockMsg(clock=t))
            self.publish_status()
        self.pub_odom.publish(convert.pose_to_odom(obs.pose, t, self.odom_frame, self.base_frame))
        self.pub_depth.publish(convert.depth_to_msg(obs.depth, t, self.camera_frame))
        self.pub_audio.publish(convert.audio_to_msg(obs.audio, self.sim.audio.sample_rate, t, self.base_frame))
        if not news:
            self.publish_status()
            self.pub_clock.publish(ClockMsg(clock=t))
        self.pub_info.publish(convert.camera_info(self.sim.library.camera, t, self.camera_frame))
        now = time.monotonic()
        if news or now - self.last_visuals >= self.visuals_period:
            self.publish_visuals(t)
            self.last_visuals = now
        self.last_publish = now

    def publish_status(self) -> None:
        st = self.sim.status
        msg = EpisodeStatus(
            episode_id=st.episode_id,
            scene_id=st.scene_id,
            sound_id=st.sound_id,
            state=st.state,
            reason=st.reason,
            step=st.step,
            max_steps=st.max_steps,
            collisions=st.collisions,
            distance_to_goal=st.distance_to_goal,
            geodesic_start=st.geodesic_start,
            oracle_actions=st.oracle_actions,
            path_length=st.path_length,
            actions=st.actions,
        )
        if st.metrics:
            msg.success = float(st.metrics["success"])
            msg.spl, msg.soft_spl, msg.sna = (float(st.metrics[k]) for k in ("spl", "soft_spl", "sna"))
        msg.header.stamp, msg.header.frame_id = convert.stamp(self.sim.stamp), "map"
        self.pub_status.publish(msg)

    def publish_scene(self) -> None:
        env = self.sim.env
        values, resolution, origin, yaw = scene_grid_in_odom(env.entry(0).scene, env.start_pose[0])
        msg = convert.occupancy_to_msg(values, resolution, origin[:2], convert.stamp(self.sim.stamp), self.odom_frame)
        msg.info.origin.orientation = convert.yaw_quaternion(yaw)
        self.pub_map.publish(msg)

    def publish_visuals(self, t) -> None:
        env = self.sim.env
        goal = points_in_odom(np.asarray(env.episodes[0].goal), env.start_pose[0])[0]
        pose = self.sim.observation.pose
        markers = MarkerArray(
            markers=[
                convert.marker(
                    "agent",
                    0,
                    Marker.ARROW,
                    pose[:2],
                    float(pose[2]),
                    (0.6, 0.15, 0.15),
                    (0.12, 0.47, 0.71),
                    t,
                    self.odom_frame,
                ),
                convert.marker(
                    "goal", 1, Marker.SPHERE, goal, 0.0, (0.4, 0.4, 0.4), (0.84, 0.15, 0.16), t, self.odom_frame
                ),  # for humans only: no node subscribes to the markers
            ]
        )
        self.pub_markers.publish(markers)
        new = points_in_odom(np.asarray(self.sim.trajectory[len(self.traj) :]), env.start_pose[0])
        self.pub_traj.publish(self.traj.extend(new, t, self.odom_frame))


def main(argv: list[str] | None = None) -> int:
    return run(SimNode, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main())
