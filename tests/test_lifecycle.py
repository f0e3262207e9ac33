"""The lifecycle node base (avgen_ros.lifecycle) and the lifecycle manager
(avgen_bringup.lifecycle_manager), in one process on this test's isolated domain:

- nothing is published or subscribed before activation, everything is undone by deactivate and
  cleanup, and the node can be brought up again;
- a configuration that fails says why, through the manager;
- a transition the current state does not have is refused, and the node keeps running;
- the manager sees heartbeats, and notices when they stop;
- a destroyed node leaves the graph while its process runs on;
- /diagnostics reports the state, the input rates and the warnings (dropped inputs);
- a real node with ``autostart`` false waits for the manager; its ``--help`` lists every parameter
  with its description.
"""

from __future__ import annotations

import subprocess
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.event_handler import EventHandler, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph import ROS2, NodeProcess
from std_msgs.msg import Int32, String

from avgen_bringup.lifecycle_manager import LifecycleError, LifecycleManager
from avgen_common.errors import AvgenError
from avgen_ros import qos
from avgen_ros.endpoints import drop_event_handlers
from avgen_ros.lifecycle import LifecycleNode
from avgen_ros.spin import spin_until

pytestmark = pytest.mark.dds


class Talker(LifecycleNode):
    """Publishes on /lc_test/out what arrives on /lc_test/in; refuses to configure when asked."""

    def __init__(self, **kwargs) -> None:
        super().__init__("lc_talker", **kwargs)
        self.declare_parameter("refuse", "")
        self.configured = 0

    def configure(self) -> None:
        why = self.get_parameter("refuse").value
        if why:
            raise AvgenError(why)
        self.configured += 1
        self.pub = self.publisher(String, "/lc_test/out", qos.COMMAND)

    def activate(self) -> None:
        self.subscribe(String, "/lc_test/in", self.on_in, qos.COMMAND)

    def on_in(self, msg: String) -> None:
        if msg.data.startswith("!"):
            self.warn("input refused: it starts with '!'")
            return
        self.pub.publish(msg)


class World:
    """The talker, a probe node and a manager on one context and executor."""

    def __init__(self, refuse: str = "") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.talker = Talker(
            context=self.context,
            parameter_overrides=[
                rclpy.parameter.Parameter("autostart", value=False),
                rclpy.parameter.Parameter("refuse", value=refuse),
                rclpy.parameter.Parameter("heartbeat_period", value=0.05),
                rclpy.parameter.Parameter("diagnostics_period", value=0.2),
            ],
        )
        self.probe = Node("lc_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.talker)
        self.executor.add_node(self.probe)
        self.heard: list[str] = []
        self.closed = False
        self.probe.create_subscription(String, "/lc_test/out", lambda m: self.heard.append(m.data), qos.COMMAND)
        self.say = self.probe.create_publisher(String, "/lc_test/in", qos.COMMAND)
        self.manager = LifecycleManager(
            self.probe, ["lc_talker"], self.spin_until, transition_timeout=10.0, bond_timeout=0.5
        )

    def spin_until(self, condition, timeout: float) -> bool:
        return spin_until(self.executor, condition, timeout, step=0.02)

    def echo(self, text: str, timeout: float = 3.0) -> bool:
        """Whether ``text`` sent to the talker comes back within ``timeout``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.say.publish(String(data=text))
            if self.spin_until(lambda: text in self.heard, 0.2):
                return True
        return False

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.executor.shutdown()
        self.talker.destroy_node()
        self.probe.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def world():
    w = World()
    yield w
    w.close()


def test_nothing_flows_until_active_and_deactivate_cleanup_undo_it(world: World) -> None:
    m = world.manager
    m.wait_ready(["lc_talker"], 10.0)
    assert m.state("lc_talker") == State.PRIMARY_STATE_UNCONFIGURED
    assert world.probe.count_subscribers("/lc_test/in") == 0 and world.probe.count_publishers("/lc_test/out") == 0
    m.transition("lc_talker", Transition.TRANSITION_CONFIGURE, "configure")
    assert m.state("lc_talker") == State.PRIMARY_STATE_INACTIVE
    assert not world.echo("inactive", timeout=0.6)  # publisher exists, but silent; nothing subscribed
    m.transition("lc_talker", Transition.TRANSITION_ACTIVATE, "activate")
    assert world.echo("hello")
    m.transition("lc_talker", Transition.TRANSITION_DEACTIVATE, "deactivate")
    assert world.spin_until(lambda: world.probe.count_subscribers("/lc_test/in") == 0, 5.0)
    assert not world.echo("deactivated", timeout=0.6)
    m.transition("lc_talker", Transition.TRANSITION_CLEANUP, "cleanup")
    assert world.spin_until(lambda: world.probe.count_publishers("/lc_test/out") == 0, 5.0)
    m.bring_up("lc_talker")  # unconfigured -> active again
    assert world.talker.configured == 2 and world.echo("again")


def test_a_failed_configuration_says_why_through_the_manager() -> None:
    w = World(refuse="checkpoint /nowhere/model.pt: no such file")
    try:
        with pytest.raises(LifecycleError, match=r"lc_talker: configure failed: .*/nowhere/model.pt: no such file"):
            w.manager.startup(10.0)
        assert w.manager.state("lc_talker") == State.PRIMARY_STATE_UNCONFIGURED  # back where it was
        assert w.probe.count_publishers("/lc_test/out") == 0
    finally:
        w.close()


def test_an_impossible_transition_is_refused_and_the_node_keeps_running(world: World) -> None:
    m = world.manager
    m.wait_ready(["lc_talker"], 10.0)
    client = world.probe.create_client(ChangeState, "/lc_talker/change_state")
    future = client.call_async(ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE)))
    assert world.spin_until(future.done, 10.0)
    assert future.result().success is False  # activate from unconfigured: refused, no crash
    m.startup(10.0)
    assert m.state("lc_talker") == State.PRIMARY_STATE_ACTIVE and world.echo("still alive")


def test_heartbeats_are_heard_and_their_silence_is_noticed(world: World) -> None:
    m = world.manager
    m.startup(10.0)
    assert world.spin_until(lambda: "lc_talker" in m.beats and m.beats["lc_talker"].state == 3, 5.0)
    assert m.unresponsive() == []
    last = m.beats["lc_talker"].received
    m.unresponsive(now=last)  # the first look only starts the clock
    assert m.unresponsive(now=last + 0.2) == []
    assert m.unresponsive(now=last + 0.4) == []  # listening all along (checked 0.2 s ago) ...
    assert m.unresponsive(now=last + 0.6) == ["lc_talker"]  # ... and 0.5 s passed without a beat
    assert m.unresponsive(now=last + 5.0) == []  # not asked for 4.4 s: the manager was deaf, not the node
    first = m.beats["lc_talker"].sequence
    assert world.spin_until(lambda: m.beats["lc_talker"].sequence > first + 3, 5.0)


def test_diagnostics_report_state_input_rates_and_warnings(world: World) -> None:
    reports: list = []
    world.probe.create_subscription(
        DiagnosticArray, "/diagnostics", lambda m: reports.extend(s for s in m.status if s.name == "/lc_talker"), 10
    )
    assert world.spin_until(lambda: any(r.message == "unconfigured" for r in reports), 5.0)
    world.manager.startup(10.0)
    for _ in range(5):
        world.say.publish(String(data="!bad"))
    assert world.echo("fine")

    def values(r) -> dict[str, str]:
        return {kv.key: kv.value for kv in r.values}

    def reported() -> bool:
        return any(values(r).get("warnings") == "5" and "/lc_test/in messages" in values(r) for r in reports)

    assert world.spin_until(reported, 5.0), [values(r) for r in reports[-3:]]
    warned = next(r for r in reports if values(r).get("warnings") == "5")
    assert warned.level == b"\x01" and "warnings" in warned.message  # WARN in the window of the bad inputs
    assert values(warned)["most frequent warning"] == "5 x input refused: it starts with '!'"
    assert values(warned)["state"] == "active"


def test_a_peer_with_incompatible_qos_or_type_is_warned_about_without_per_entity_event_handlers(
    world: World,
) -> None:
    world.manager.startup(10.0)
    told: list[str] = []
    world.talker.endpoints.warn = told.append  # what the node logs, from its timer or from here
    # a best-effort publisher cannot serve the talker's reliable subscription; an Int32
    # subscription on the talker's String output gets nothing
    world.probe.create_publisher(String, "/lc_test/in", qos.SENSOR)
    other = rclpy.Context()  # a participant of its own: DDS refuses two types for a topic in one
    rclpy.init(context=other)
    stranger = Node("lc_stranger", context=other)
    try:
        stranger.create_subscription(Int32, "/lc_test/out", lambda m: None, qos.COMMAND)

        def warned() -> bool:
            world.talker.endpoints.check()
            return any("reliable subscription" in t for t in told) and any("std_msgs/msg/Int32" in t for t in told)

        assert world.spin_until(warned, 5.0), told
    finally:
        stranger.destroy_node()
        other.try_shutdown()
    assert "/lc_stranger" in next(t for t in told if "Int32" in t)
    qos_warning = next(t for t in told if "reliable subscription" in t)
    assert "/lc_probe" in qos_warning and "/lc_test/in" in qos_warning and "incompatible QoS" in qos_warning
    n = len(told)
    world.talker.endpoints.check()
    assert len(told) == n  # once per peer, not once per check
    assert world.echo("still served")  # the compatible publisher still gets through
    # no QoS event handler of the talker's entities (rclpy's own included) is left for the executor
    assert not any(isinstance(w, EventHandler) for w in world.talker.waitables)
    assert all(not e.event_handlers for e in (*world.talker.publishers, *world.talker.subscriptions))
    # a handler given on purpose is kept
    mine = world.talker.create_subscription(
        String,
        "/lc_test/watched",
        lambda m: None,
        qos.COMMAND,
        event_callbacks=SubscriptionEventCallbacks(incompatible_qos=lambda e: None, use_default_callbacks=False),
    )
    assert drop_event_handlers(world.talker) == 0
    assert len(mine.event_handlers) == 1 and mine.event_handlers[0] in list(world.talker.waitables)


def test_a_destroyed_node_leaves_the_graph() -> None:
    """rclpy's LifecycleNode keeps its rcl node alive in its state machine: without our
    destroy_node, a node destroyed in a running process stays listed (with services nobody
    answers) until the process exits, and every later `ros2 lifecycle get` waits on it."""
    observer = rclpy.Context()
    rclpy.init(context=observer)
    watcher = Node("lc_watcher", context=observer)

    def listed() -> bool:
        return ("lc_talker", "/") in watcher.get_node_names_and_namespaces()

    def wait(condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            time.sleep(0.05)
        return condition()

    w = World()
    try:
        assert wait(listed, 10.0), "the talker was never discovered"
        w.manager.startup(10.0)
        w.close()
        assert wait(lambda: not listed(), 10.0), "the destroyed talker is still in the graph"
        assert w.talker.state_id == State.PRIMARY_STATE_FINALIZED and not w.talker.is_active  # no crash
        assert not any(s.startswith("/lc_talker/") for s, _ in watcher.get_service_names_and_types())
    finally:
        w.close()
        watcher.destroy_node()
        observer.try_shutdown()


def test_a_node_without_autostart_waits_for_the_manager(tmp_path) -> None:
    proc = NodeProcess("avgen_perception", "acoustic_node", "-p", "autostart:=false", log_dir=tmp_path)
    probe = rclpy.Context()
    rclpy.init(context=probe)
    node = Node("lc_probe2", context=probe)
    executor = SingleThreadedExecutor(context=probe)
    executor.add_node(node)

    try:
        manager = LifecycleManager(node, ["acoustic_node"], lambda c, t: spin_until(executor, c, t))
        manager.wait_ready(["acoustic_node"], 60.0)
        assert manager.state("acoustic_node") == State.PRIMARY_STATE_UNCONFIGURED
        assert node.count_publishers("/avgen/acoustic_map") == 0
        manager.startup(60.0)
        assert manager.state("acoustic_node") == State.PRIMARY_STATE_ACTIVE
        assert spin_until(executor, lambda: node.count_subscribers("/avgen/audio") == 1, 10.0)
        assert proc.alive()
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.try_shutdown()
        proc.stop()


@pytest.mark.parametrize(
    ("package", "executable", "expected"),
    [
        ("avgen_policy", "policy_node", ["checkpoint", "seed", "frame_id", "sample_rate", "threads", "device"]),
        ("avgen_sim", "sim_node", ["sim.max_steps", "republish_after", "start_episode", "visuals_period"]),
    ],
)
def test_help_lists_every_parameter_with_its_description(package: str, executable: str, expected: list[str]) -> None:
    r = subprocess.run([str(ROS2), "run", package, executable, "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    params = r.stdout.split("parameters (also: ros2 param describe", 1)[1].splitlines()[1:]
    names = [line.split()[0] for line in params if line.startswith("  ") and not line.startswith("      ")]
    for name in [*expected, "autostart", "heartbeat_period"]:
        assert name in names, f"{name} missing from --help:\n{r.stdout}"
    for i, line in enumerate(params):  # every parameter line is followed by its description
        if line.startswith("  ") and not line.startswith("      "):
            assert i + 1 < len(params) and params[i + 1].startswith("      ") and params[i + 1].strip(), line
