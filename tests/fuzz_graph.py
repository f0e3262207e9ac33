"""planner_node, policy_node, sim_node and navigator_node as a user runs them (``ros2 run``), for
the message fuzz over DDS (test_fuzz_messages.py): the four processes start together (their
start-up overlaps) and each one's topics and services are remapped under a prefix of its own, so
the nodes never hear each other and only the fuzzer talks to them (sim_node and navigator_node
share one: the navigator starts its episodes through that sim).

Each driver sends a valid step (or request, or goal) until the node has answered it, so that a
test can tell "still processed after the burst" from "the burst was dropped"; every wait is on a
condition with a timeout.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from action_msgs.msg import GoalStatus
from action_msgs.srv import CancelGoal
from fuzz import Corpus
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph import NodeProcess, Probe
from std_srvs.srv import Trigger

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
from avgen_ros import convert, qos
from avgen_ros.lifecycle import HEARTBEAT_TOPIC

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
PLANNER, POLICY, SIM = "/fuzz_planner", "/fuzz_policy", "/fuzz_sim"
TOPICS = {  # node: what it subscribes, publishes, serves or calls (remapped under its prefix)
    "planner_node": (
        "/avgen/occupancy", "/odom", "/avgen/waypoint", "/avgen/episode",
        "/avgen/action", "/avgen/plan", "/avgen/waypoint_marker", "/avgen/decision_request",
    ),
    "policy_node": (
        "/avgen/audio", "/avgen/episode", "/odom", "/avgen/occupancy", "/avgen/acoustic_map",
        "/avgen/decision_request", "/avgen/waypoint",
    ),
    "sim_node": (
        "/clock", "/avgen/audio", "/camera/depth/image_raw", "/camera/depth/camera_info", "/odom",
        "/avgen/episode", "/avgen/scene_map", "/avgen/markers", "/avgen/trajectory", "/avgen/action",
        "/avgen/reset_episode", "/avgen/stop_episode",
    ),
    "navigator_node": ("/avgen/episode", "/avgen/waypoint", "/avgen/reset_episode", "/avgen/stop_episode"),
}  # fmt: skip


def remapped(prefix: str, node: str) -> list[str]:
    args = []
    for name in TOPICS[node]:
        args += ["-r", f"{name}:={prefix}{name}"]
    return args


def stamp_of(msg: Any) -> float:
    return convert.seconds(msg.header.stamp)


class Recent:
    """The last messages of a topic (a long run must not keep them all)."""

    def __init__(self, keep: int = 64) -> None:
        self.keep = keep
        self.items: list[Any] = []

    def __call__(self, msg: Any) -> None:
        self.items.append(msg)
        del self.items[: -self.keep]

    def stamped(self, t: float) -> list[Any]:
        return [m for m in self.items if stamp_of(m) == t]


class FuzzGraph:
    """The four node processes and one probe node that talks to all of them."""

    def __init__(self, log_dir: Path) -> None:
        off = ("-p", "use_sim_time:=false")
        self.started = time.monotonic()
        # The tests read the nodes' warnings while they run: their logs unbuffered (the suite buffers
        # them, and a warning could sit in a node's buffer when its log was read).
        buffered = os.environ.get("RCUTILS_LOGGING_BUFFERED_STREAM")
        os.environ["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
        self.procs = {
            "planner_node": NodeProcess(
                "avgen_planner", "planner_node", *off, "-p", "decision.retry_after:=1.0",
                *remapped(PLANNER, "planner_node"), log_dir=log_dir,
            ),
            "policy_node": NodeProcess(
                "avgen_policy", "policy_node", *off, *remapped(POLICY, "policy_node"), log_dir=log_dir
            ),
            "sim_node": NodeProcess(
                "avgen_sim", "sim_node", "-p", "republish_after:=0.5", "-p", "visuals_period:=1.0",
                "-p", "start_episode:=test_unheard/0",  # its scenes are built while the others start
                *remapped(SIM, "sim_node"), log_dir=log_dir,
            ),
            "navigator_node": NodeProcess(
                "avgen_bringup", "navigator_node", *off, *remapped(SIM, "navigator_node"), log_dir=log_dir
            ),
        }  # fmt: skip
        if buffered is None:
            os.environ.pop("RCUTILS_LOGGING_BUFFERED_STREAM")
        else:
            os.environ["RCUTILS_LOGGING_BUFFERED_STREAM"] = buffered
        self.probe = Probe("fuzzer")
        self._drivers: dict[str, Any] = {}

    def driver(self, node: str) -> Any:
        """The node's driver, made (and the node waited for) on first use."""
        if node not in self._drivers:
            make = {"planner_node": PlannerDriver, "policy_node": PolicyDriver, "sim_node": SimDriver}
            if node == "navigator_node":
                self._drivers[node] = NavigatorDriver(self.probe, self.driver("sim_node"))
            else:
                self._drivers[node] = make[node](self.probe)
        return self._drivers[node]

    def alive(self, node: str) -> bool:
        return self.procs[node].alive()

    def log(self, node: str) -> str:
        return self.procs[node].log()

    def seconds(self) -> float:
        """How long the nodes have run (their logs' rate limit is judged over it)."""
        return time.monotonic() - self.started

    def close(self) -> None:
        for driver in self._drivers.values():
            driver.close()
        self.probe.close()
        stopping = [threading.Thread(target=p.stop) for p in self.procs.values()]  # together: ~2 s each
        for thread in stopping:
            thread.start()
        for thread in stopping:
            thread.join()


class PlannerDriver:
    """planner_node: occupancy + odometry of a step -> a decision request; a waypoint answering
    it -> an action (and a plan) for that step."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        n = probe.node
        self.occupancy = n.create_publisher(OccupancyGrid, PLANNER + "/avgen/occupancy", qos.MAP)
        self.odom = n.create_publisher(Odometry, PLANNER + "/odom", RELIABLE)
        self.waypoint = n.create_publisher(Waypoint, PLANNER + "/avgen/waypoint", qos.COMMAND)
        self.episode = n.create_publisher(EpisodeStatus, PLANNER + "/avgen/episode", qos.COMMAND)
        self.requests, self.actions, self.plans = Recent(), Recent(), Recent()
        n.create_subscription(DecisionRequest, PLANNER + "/avgen/decision_request", self.requests, qos.COMMAND)
        n.create_subscription(DiscreteAction, PLANNER + "/avgen/action", self.actions, qos.COMMAND)
        n.create_subscription(PathMsg, PLANNER + "/avgen/plan", self.plans, qos.COMMAND)
        for pub in (self.occupancy, self.odom, self.waypoint, self.episode):
            probe.wait_for_subscribers(pub, timeout=90)
        probe.wait_for_publishers(PLANNER + "/avgen/action", timeout=90)

    def valid_step(
        self,
        c: Corpus,
        t: float,
        pose: np.ndarray,
        status: EpisodeStatus,
        pick: Callable[[DecisionRequest], int],
        before: Callable[[DecisionRequest], None] | None = None,
        timeout: float = 10.0,
    ) -> tuple[DecisionRequest | None, int | None, DiscreteAction]:
        """Send the step's status, map and pose until the planner acts on stamp ``t``; a decision
        request of ``t`` is answered with the waypoint ``pick(request)`` (after ``before(request)``,
        once: the fuzz of a pending request's answer): (the request and the index, or None where
        it acted on its current waypoint, the action)."""
        grid = c.occupancy_valid(t)
        odom = c.odom_valid(t, pose)
        request, index = None, None
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            asked = self.requests.stamped(t)
            answered = request is not None
            if asked:
                if before is not None and request is None:
                    before(asked[-1])
                request = asked[-1]
                index = pick(request)
                msg = Waypoint(request_id=request.request_id, index=index, spacing=1.0)
                msg.header.stamp = request.header.stamp
                self.waypoint.publish(msg)
            if not asked or answered:  # the step again, as the sim re-sends it: the planner may
                # have forgotten the request it answers (an odometry jump after it was sent)
                self.episode.publish(status)
                self.occupancy.publish(grid)
                self.odom.publish(odom)
            n = len(asked)
            self.probe.spin_until(lambda n=n: bool(self.actions.stamped(t)) or len(self.requests.stamped(t)) > n, 1.0)
            if self.actions.stamped(t):
                return request, index, self.actions.stamped(t)[-1]
        raise AssertionError(f"planner_node did not act on the valid step {t} within {timeout} s")

    def close(self) -> None:
        pass


class PolicyDriver:
    """policy_node (av_gen): audio, odometry, both maps and the status of a step, and a decision
    request of that stamp -> a waypoint answering it."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        n = probe.node
        self.audio = n.create_publisher(BinauralAudio, POLICY + "/avgen/audio", RELIABLE)
        self.odom = n.create_publisher(Odometry, POLICY + "/odom", RELIABLE)
        self.occupancy = n.create_publisher(OccupancyGrid, POLICY + "/avgen/occupancy", qos.MAP)
        self.acoustic = n.create_publisher(AcousticGrid, POLICY + "/avgen/acoustic_map", qos.MAP)
        self.request = n.create_publisher(DecisionRequest, POLICY + "/avgen/decision_request", qos.COMMAND)
        self.episode = n.create_publisher(EpisodeStatus, POLICY + "/avgen/episode", qos.COMMAND)
        self.waypoints = Recent()
        n.create_subscription(Waypoint, POLICY + "/avgen/waypoint", self.waypoints, qos.COMMAND)
        for pub in (self.audio, self.odom, self.occupancy, self.acoustic, self.request, self.episode):
            probe.wait_for_subscribers(pub, timeout=90)

    def valid_step(
        self, c: Corpus, t: float, request_id: int, episode_id: str, step: int, timeout: float = 10.0
    ) -> Waypoint:
        """Send the step's inputs and a request until the waypoint answering it comes."""
        t0 = time.monotonic()
        status = EpisodeStatus(episode_id=episode_id, step=step, max_steps=500)
        status.header.stamp = convert.stamp(t)
        request = DecisionRequest(request_id=request_id, reason=0, navigable=[True] * 81)
        request.header.stamp = convert.stamp(t)

        def answered() -> list[Waypoint]:
            return [w for w in self.waypoints.stamped(t) if w.request_id == request_id]

        while time.monotonic() - t0 < timeout:
            self.episode.publish(status)
            self.odom.publish(c.odom_valid(t))
            self.audio.publish(c.audio_valid(t))
            self.occupancy.publish(c.occupancy_valid(t))
            self.acoustic.publish(c.acoustic_valid(t))
            self.request.publish(request)
            if self.probe.spin_until(lambda: bool(answered()), 1.0):
                return answered()[-1]
        raise AssertionError(f"no waypoint for the valid request {request_id} at {t} within {timeout} s")

    def close(self) -> None:
        pass


class SimDriver:
    """sim_node: reset and stop services, actions that answer (or not) its current step."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        n = probe.node
        self.action = n.create_publisher(DiscreteAction, SIM + "/avgen/action", qos.COMMAND)
        self.statuses = Recent(256)
        n.create_subscription(EpisodeStatus, SIM + "/avgen/episode", self.statuses, qos.COMMAND)
        self.reset_client = n.create_client(ResetEpisode, SIM + "/avgen/reset_episode")
        self.stop_client = n.create_client(Trigger, SIM + "/avgen/stop_episode")
        if not probe.spin_until(
            lambda: self.reset_client.service_is_ready() and self.stop_client.service_is_ready(), 90
        ):
            raise TimeoutError("sim_node's services did not come up within 90 s")
        probe.wait_for_subscribers(self.action, timeout=90)

    def call(self, client, request, timeout: float = 30.0):
        """One service call; the response, or None after ``timeout`` s."""
        future = client.call_async(request)
        if self.probe.spin_until(future.done, timeout):
            return future.result()
        client.remove_pending_request(future)
        return None

    def reset(self, request: ResetEpisode.Request, attempts: int = 3) -> ResetEpisode.Response:
        """A reset, sent again without an answer (the first one after discovery can be lost)."""
        for _ in range(attempts):
            response = self.call(self.reset_client, request, 20.0)
            if response is not None:
                return response
        raise AssertionError(f"no answer to {request} within {attempts * 20} s")

    def current(self, episode_id: str) -> EpisodeStatus | None:
        ours = [s for s in self.statuses.items if s.episode_id == episode_id]
        return ours[-1] if ours else None

    def close(self) -> None:
        pass


class NavigatorDriver:
    """navigator_node: FindSound goals (through its sim_node), cancels, statuses, heartbeats."""

    def __init__(self, probe: Probe, sim: SimDriver) -> None:
        self.probe, self.sim = probe, sim
        n = probe.node
        self.client = ActionClient(n, FindSound, "/avgen/find_sound")
        self.cancel = n.create_client(CancelGoal, "/avgen/find_sound/_action/cancel_goal")
        self.episode = n.create_publisher(EpisodeStatus, SIM + "/avgen/episode", qos.COMMAND)
        self.waypoint = n.create_publisher(Waypoint, SIM + "/avgen/waypoint", qos.COMMAND)
        self.heartbeat = n.create_publisher(Heartbeat, HEARTBEAT_TOPIC, qos.HEARTBEAT)
        self.beats = Recent(16)
        n.create_subscription(Heartbeat, HEARTBEAT_TOPIC, self.beats, qos.HEARTBEAT)
        if not probe.spin_until(lambda: self.client.server_is_ready() and self.cancel.service_is_ready(), 90):
            raise TimeoutError("navigator_node's FindSound server did not come up within 90 s")
        probe.wait_for_subscribers(self.episode, 2, timeout=90)  # the navigator's and the probe's own

    def send(self, goal: FindSound.Goal, timeout: float = 20.0):
        """Send a goal: its handle once the navigator has answered (accepted or not)."""
        for _ in range(3):  # a request right after discovery can be lost
            future = self.client.send_goal_async(goal)
            if self.probe.spin_until(future.done, timeout / 3):
                return future.result()
        raise AssertionError(f"no answer to the goal {goal} within {timeout} s")

    def result(self, handle, timeout: float = 30.0) -> tuple[int, FindSound.Result]:
        """(status, result) of an accepted goal."""
        future = handle.get_result_async()
        if not self.probe.spin_until(future.done, timeout):
            raise AssertionError(f"no result of the goal within {timeout} s")
        r = future.result()
        return r.status, r.result

    def finish(self, handle, episode_id: str, timeout: float = 30.0) -> tuple[int, FindSound.Result]:
        """End a running goal's episode the valid way: STOP at the sim's current step."""
        sim = self.sim
        if not self.probe.spin_until(lambda: sim.current(episode_id) is not None, timeout):
            raise AssertionError(f"no status of {episode_id} within {timeout} s")
        result = handle.get_result_async()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not result.done():
            status = sim.current(episode_id)
            msg = DiscreteAction(action=DiscreteAction.STOP)
            msg.header.stamp = status.header.stamp
            sim.action.publish(msg)
            self.probe.spin_until(result.done, 1.0)
        if not result.done():
            raise AssertionError(f"the goal of {episode_id} did not end within {timeout} s of a STOP")
        return result.result().status, result.result().result

    def wait_for_sim_heartbeats(self, timeout: float = 10.0) -> None:
        """Until sim_node's own heartbeats (two in sequence) follow the fuzzed ones: the navigator
        reads a restart of sim_node from a sequence going back, so a goal sent while the last
        fuzzed sequence is its newest would be aborted as lost."""
        del self.beats.items[:]

        def counting() -> bool:
            seqs = [b.sequence for b in self.beats.items if b.node == "/sim_node"]
            return any(b == a + 1 for a, b in itertools.pairwise(seqs))

        if not self.probe.spin_until(counting, timeout):
            raise AssertionError(f"no heartbeats of sim_node within {timeout} s")

    def close(self) -> None:
        self.client.destroy()


SUCCEEDED, ABORTED, CANCELED = GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED
