"""What each node does with a message, in-process and without ROS transport: the conversion and
core calls of its callbacks, for the core-level fuzz (fuzz.run_core). Each handler takes one
message and raises what the node's callback would see; a node turns an AvgenError into a
rate-limited warning, anything else would end its spin."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from avgen_perception.acoustic_map import AcousticMap
from avgen_perception.occupancy import OccupancyMap
from avgen_perception.sync import Decision, DecisionSync, MapFeed, StepSync
from avgen_planner.decision import DecisionLoop
from avgen_ros import convert
from avgen_sim.depth import DepthCamera

Handlers = dict[str, Callable[[Any], Any]]


def occupancy_node() -> Handlers:
    camera = DepthCamera()
    omap = OccupancyMap(camera=camera)
    feed = MapFeed(
        omap, lambda t: convert.occupancy_to_cdr(omap.to_grid_values(), omap.resolution, omap.origin, convert.stamp(t))
    )
    return {
        "depth": lambda m: feed.observation(
            convert.seconds(m.header.stamp), convert.msg_to_depth(m, (camera.height, camera.width))
        ),
        "odom": lambda m: feed.pose(convert.seconds(m.header.stamp), convert.odom_to_pose(m)),
        "episode": lambda m: feed.new_episode(convert.seconds(m.header.stamp)),
    }


def acoustic_node(sample_rate: int = 16000) -> Handlers:
    amap = AcousticMap()
    feed = MapFeed(
        amap,
        lambda t: convert.acoustic_to_msg(amap.values, amap.config.resolution, amap.origin, convert.stamp(t)),
    )
    return {
        "audio": lambda m: feed.observation(convert.seconds(m.header.stamp), convert.msg_to_audio(m, sample_rate)),
        "odom": lambda m: feed.pose(convert.seconds(m.header.stamp), convert.odom_to_pose(m)),
        "episode": lambda m: feed.new_episode(convert.seconds(m.header.stamp)),
    }


def planner_node() -> Handlers:
    loop, sync = DecisionLoop(), StepSync()

    def act(steps) -> None:
        for t, occupancy, pose in steps:
            loop.on_step(t, occupancy, pose, time.monotonic())

    def on_map(m) -> None:
        occupancy = OccupancyMap.from_grid_values(
            convert.msg_to_occupancy(m), m.info.resolution, convert.grid_origin(m)
        )
        act(sync.grid(convert.seconds(m.header.stamp), occupancy))

    def on_odom(m) -> None:
        jumped, ready = sync.odom(convert.seconds(m.header.stamp), convert.odom_to_pose(m))
        if jumped:
            loop.reset()
        act(ready)

    def on_episode(m) -> None:
        reset, ready = sync.episode(m.episode_id, convert.seconds(m.header.stamp), m.step, loop.last_stamp)
        if reset:
            loop.reset()
        act(ready)

    def on_waypoint(m) -> None:
        loop.on_waypoint(m.request_id, m.index, time.monotonic())
        loop.on_timer(time.monotonic())

    return {"occupancy": on_map, "odom": on_odom, "episode": on_episode, "waypoint": on_waypoint}


def policy_node(runner, sample_rate: int = 16000) -> Handlers:
    """``runner``: an avgen_policy.runner.PolicyRunner (loading one costs a second or two)."""
    sync = DecisionSync(runner.waypoints)

    def dispatch(ready) -> None:
        for item in ready:
            if isinstance(item, Decision):
                if runner.waypoints:
                    inp = item.inputs
                    occupancy = OccupancyMap.from_grid_values(*inp["occupancy"])
                    obs = runner.observation(
                        inp["audio"], inp["odom"], occupancy, *inp["acoustic"], item.request.navigable
                    )
                    answer = runner.decide(obs, inp["odom"])
                else:
                    answer = runner.decide(
                        runner.observation(item.inputs["audio"], None, depth=item.inputs["depth"]), None
                    )
                sync.answered(item, answer)

    def add(name: str, m, value) -> None:
        dispatch(sync.add(name, convert.seconds(m.header.stamp), value))

    handlers: Handlers = {
        "audio": lambda m: add("audio", m, convert.msg_to_audio(m, sample_rate, samples=sample_rate)),
        "episode": lambda m: dispatch(sync.episode(m.episode_id, convert.seconds(m.header.stamp), m.step)[1]),
    }
    if runner.waypoints:
        handlers |= {
            "odom": lambda m: add("odom", m, convert.odom_to_pose(m)),
            "occupancy": lambda m: add(
                "occupancy", m, (convert.msg_to_occupancy(m, square=True), m.info.resolution, convert.grid_origin(m))
            ),
            "acoustic": lambda m: add("acoustic", m, (convert.msg_to_acoustic(m), m.info.resolution)),
            "request": lambda m: dispatch(sync.request(m.request_id, convert.seconds(m.header.stamp), m)),
        }
    else:
        depth_shape = runner.config.model.depth_shape
        handlers["depth"] = lambda m: add("depth", m, convert.msg_to_depth(m, depth_shape))
    return handlers


def sim_node(sim) -> Handlers:
    """``sim``: an avgen_sim.simloop.SimulationLoop with an episode running."""
    from avgen_sim.errors import AvgenError
    from avgen_sim.simloop import MODES

    names = {v: k for k, v in MODES.items()}

    def on_reset(r) -> None:
        mode = names.get(r.mode)
        if mode is None:
            raise AvgenError(f"unknown mode {r.mode}")
        sim.reset(sim.episode_for(mode, r.split, r.index, r.seed, r.map_yaml, r.sound))

    def on_action(m) -> None:
        if sim.running:
            sim.act(m.action, convert.seconds(m.header.stamp))

    return {"action": on_action, "reset": on_reset}


def navigator_node() -> Handlers:
    from avgen_bringup.navigation import EpisodeTracker

    tracker = EpisodeTracker("fuzz/0")
    return {
        "episode": lambda m: (tracker.status(m), tracker.outcome()),
        "waypoint": lambda m: tracker.waypoint(m.request_id, m.target.x, m.target.y),
    }


def interleave(streams: dict[str, Callable[[], tuple[str, Any]]], n: int, step: Callable[[], float], every: int = 8):
    """``n`` messages drawn round-robin from ``streams`` (name -> corpus method), the valid
    stream advancing one step every ``every`` messages: ``(name, cause, message)``."""
    names = list(streams)
    for i in range(n):
        if i % every == every - 1:
            step()
        name = names[i % len(names)]
        cause, msg = streams[name]()
        yield name, cause, msg
