"""The lifecycle node every AV-GeN node is (as Nav2's nav2_util::LifecycleNode).

A node declares its parameters in its constructor and does nothing else there. The transitions
call the node's hooks:

- ``configure()`` reads and checks the parameters, loads what the node needs (scenes,
  checkpoints) and creates its publishers (lifecycle publishers: silent until activated);
- ``activate()`` creates its subscriptions, timers and services (with :meth:`subscribe`,
  :meth:`timer` and :meth:`service`, so that deactivating can undo them);
- ``deactivate()`` and ``cleanup()`` undo what activate and configure did (the base class
  destroys what the helpers made, the hooks drop the rest).

A hook that raises :class:`AvgenError` (or ``ValueError`` / ``OSError`` for bad values and
files) fails its transition: the node logs why, returns to the state it came from, and reports
the reason in its heartbeat's ``message``, so a lifecycle manager can say what went wrong.

Every node reports its health on /diagnostics (``diagnostic_msgs/DiagnosticArray``, every
``diagnostics_period`` s): per input topic the message rate and callback latency, the inputs it
refused (bad messages), and node-specific values such as cache sizes. With each report it also
checks its topics' peers (:class:`avgen_ros.endpoints.EndpointWatch`) and warns about one whose QoS
or type cannot match; its publishers and subscriptions carry no QoS event handlers of their own
(each would be checked on every wake-up of the executor).

Every node publishes an ``avgen_msgs/Heartbeat`` every ``heartbeat_period`` seconds of wall
clock from its own executor, in every state: a manager that stops hearing an active node knows
its executor is stuck or its process gone (Nav2's bond). With ``autostart`` (the default) a node
started on its own (``ros2 run``) configures and activates itself; the stack's lifecycle manager
starts nodes with ``autostart:=false`` and drives the transitions itself.

Test hook: with ``AVGEN_FAULTS`` set (avgen_ros.faults), :meth:`LifecycleNode.subscribe` drops,
duplicates and delays a share of the incoming messages before their callbacks, and the node says
so when it starts and prints the counts when it is destroyed.
"""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lifecycle_msgs.msg import State
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.lifecycle import Node as RclpyLifecycleNode

from avgen_common.errors import AvgenError
from avgen_msgs.msg import Heartbeat
from avgen_ros import faults, qos
from avgen_ros.endpoints import EndpointWatch, drop_event_handlers, no_publisher_events, no_subscription_events
from avgen_ros.health import NodeHealth
from avgen_ros.node import RateLimitedWarnings

HEARTBEAT_TOPIC = "/avgen/heartbeat"
DIAGNOSTICS_TOPIC = "/diagnostics"
TRANSITION_ERRORS = (AvgenError, ValueError, OSError)  # bad input: a failed transition, not a crash

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


def descriptor(description: str, low: float | None = None, high: float | None = None) -> ParameterDescriptor:
    """A parameter's self-description (``ros2 param describe`` and ``--help`` show it), with a
    range where it has one (an integer range when both ends are ints)."""
    desc = ParameterDescriptor(description=description)
    if isinstance(low, int) and isinstance(high, int):
        desc.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    elif low is not None or high is not None:
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=float("-inf") if low is None else float(low),
                to_value=float("inf") if high is None else float(high),
                step=0.0,
            )
        ]
    return desc


class LifecycleNode(RclpyLifecycleNode):
    """Base of the AV-GeN nodes: hooks per transition, tracked activation resources, heartbeat."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        drop_event_handlers(self)  # rclpy's own entities' (EndpointWatch warns instead)
        self.health = NodeHealth(time.monotonic())
        self.warn = RateLimitedWarnings(self, count=self.health.refused)
        self.endpoints = EndpointWatch(self, self.warn)
        self.autostart = bool(
            self.declare_parameter(
                "autostart",
                True,
                descriptor(
                    "configure and activate at start-up (true when started on its own; the stack's "
                    "lifecycle manager sets false and drives the transitions)"
                ),
            ).value
        )
        period = float(
            self.declare_parameter(
                "heartbeat_period",
                0.25,
                descriptor("seconds of wall clock between two heartbeats on /avgen/heartbeat", low=0.01, high=60.0),
            ).value
        )
        self._made: list[tuple[Callable[[Any], Any], Any]] = []  # (destroy, entity) of activate()
        self._destroyed = False  # destroy_node has run: the state machine is gone
        self._lifecycle_pubs: list = []
        self._failure = ""
        self._sequence = 0
        self._heartbeat = self.create_publisher(
            Heartbeat, HEARTBEAT_TOPIC, qos.HEARTBEAT, event_callbacks=no_publisher_events()
        )
        self.create_timer(period, self._beat, clock=Clock(clock_type=ClockType.STEADY_TIME))
        diagnostics_period = float(
            self.declare_parameter(
                "diagnostics_period",
                1.0,
                descriptor(
                    "wall seconds between two reports on /diagnostics (rates, latencies, refused inputs)", low=0.1
                ),
            ).value
        )
        self._diagnostics = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, qos.COMMAND, event_callbacks=no_publisher_events()
        )
        self.create_timer(diagnostics_period, self._report, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._faults = faults.from_environment(name)  # the test hook; None unless AVGEN_FAULTS is set
        self._delayed: list[tuple[float, Callable[[Any], None], Any]] = []  # (due, deliver, message)
        if self._faults is not None:
            f = self._faults
            self.get_logger().warning(
                f"{faults.ENV} (a test hook) is set: dropping {f.drop:g}, duplicating {f.dup:g} and delaying "
                f"{f.delay:g} of the incoming messages by {f.delay_ms:g} ms (seed {f.seed})"
            )
            self.create_timer(0.01, self._deliver_delayed, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- hooks of the subclasses ------------------------------------------------------------------
    def configure(self) -> None:
        """Read and check parameters, load what the node needs, create publishers."""

    def activate(self) -> None:
        """Create subscriptions, timers and services (with the helpers below)."""

    def deactivate(self) -> None:
        """Stop what activate() started beyond the helpers' entities (they are destroyed)."""

    def cleanup(self) -> None:
        """Drop what configure() loaded (publishers are destroyed by the base class)."""

    def diagnostic_values(self) -> dict[str, object]:
        """Node-specific values for /diagnostics (cache sizes, counts); called once per report."""
        return {}

    # -- entities ---------------------------------------------------------------------------------
    def publisher(self, msg_type, topic: str, qos_profile):
        """A lifecycle publisher: publishes only while the node is active."""
        pub = self.create_lifecycle_publisher(msg_type, topic, qos_profile, event_callbacks=no_publisher_events())
        self._lifecycle_pubs.append(pub)
        return pub

    def subscribe(self, msg_type, topic: str, callback, qos_profile):
        """A subscription of the activation, its rate and callback latency on /diagnostics."""
        health = self.health

        def timed(msg) -> None:
            t0 = time.perf_counter()
            try:
                callback(msg)
            finally:
                health.message(topic, time.perf_counter() - t0)

        sub = self.create_subscription(
            msg_type, topic, self._with_faults(timed), qos_profile, event_callbacks=no_subscription_events()
        )
        self._made.append((self.destroy_subscription, sub))
        return sub

    def _with_faults(self, deliver: Callable[[Any], None]) -> Callable[[Any], None]:
        """``deliver`` itself, or (AVGEN_FAULTS) one that drops, duplicates or delays messages."""
        spec = self._faults
        if spec is None:
            return deliver

        def faulty(msg) -> None:
            fate = spec.fate()
            if fate == faults.DROP:
                return
            if fate == faults.DELAY:
                self._delayed.append((time.monotonic() + spec.delay_ms / 1000.0, deliver, msg))
                return
            deliver(msg)
            if fate == faults.DUPLICATE:
                deliver(msg)

        return faulty

    def _deliver_delayed(self) -> None:
        now = time.monotonic()
        due = [d for d in self._delayed if d[0] <= now]
        if due:
            self._delayed = [d for d in self._delayed if d[0] > now]
            for _, deliver, msg in due:
                deliver(msg)

    def timer(self, period: float, callback, steady: bool = True):
        """A timer of the activation (wall clock by default: the loop's timeouts are wall time)."""
        clock = Clock(clock_type=ClockType.STEADY_TIME) if steady else None
        t = self.create_timer(period, callback, clock=clock)
        self._made.append((self.destroy_timer, t))
        return t

    def service(self, srv_type, name: str, callback):
        srv = self.create_service(srv_type, name, callback)
        self._made.append((self.destroy_service, srv))
        return srv

    def add_activation_entity(self, destroy: Callable[[Any], Any], entity: Any) -> None:
        """Something else activate() made (an action server, say), destroyed on deactivate."""
        self._made.append((destroy, entity))

    @property
    def state_id(self) -> int:
        """The current primary or transition state; finalized once the node is destroyed."""
        if self._destroyed:
            return State.PRIMARY_STATE_FINALIZED
        return int(self._state_machine.current_state[0])

    @property
    def is_active(self) -> bool:
        return self.state_id == State.PRIMARY_STATE_ACTIVE

    @property
    def failure(self) -> str:
        """Why the last transition failed ("" when it did not)."""
        return self._failure

    # -- transitions ------------------------------------------------------------------------------
    def _LifecycleNodeMixin__on_change_state(self, request, response):  # noqa: N802 - rclpy's name
        """The change_state service. rclpy raises out of the executor (the node dies) when asked
        for a transition the current state does not have; here that is a refused request."""
        try:
            return super()._LifecycleNodeMixin__on_change_state(request, response)
        except RCLError:
            label = self._state_machine.current_state[1]
            t = request.transition
            self.warn(f"refused transition '{t.label or t.id}': not possible from state {label}")
            response.success = False
            return response

    def _fail(self, transition: str, exc: BaseException) -> TransitionCallbackReturn:
        self._failure = f"{transition} failed: {exc}"
        self.get_logger().error(self._failure)
        return FAILURE

    def _destroy_made(self) -> None:
        self._delayed.clear()  # held back for subscriptions that are going away
        while self._made:
            destroy, entity = self._made.pop()
            destroy(entity)

    def _destroy_publishers(self) -> None:
        while self._lifecycle_pubs:
            self.destroy_lifecycle_publisher(self._lifecycle_pubs.pop())

    def _hook(self, transition: str, hook: Callable[[], None], undo: Callable[[], None]) -> TransitionCallbackReturn:
        self._failure = ""
        try:
            hook()
        except TRANSITION_ERRORS as exc:
            undo()
            return self._fail(transition, exc)
        except Exception:  # a bug: rclpy turns it into the error transition without a word
            self._failure = f"{transition} raised:\n{traceback.format_exc().rstrip()}"
            self.get_logger().error(self._failure)
            raise
        return SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = self._hook("configure", self.configure, self._destroy_publishers)
        return ret if ret != SUCCESS else super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = self._hook("activate", self.activate, self._destroy_made)
        return ret if ret != SUCCESS else super().on_activate(state)  # enables the lifecycle publishers

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_made()
        self.deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_publishers()
        self.cleanup()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_made()
        self._destroy_publishers()
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """An unexpected exception in a hook: log it, undo everything, back to unconfigured."""
        self._failure = self._failure or "a transition raised an unexpected error (see the log above)"
        self._destroy_made()
        self._destroy_publishers()
        return SUCCESS

    def autostart_transitions(self) -> None:
        """``autostart``: configure and activate now; a failure is an :class:`AvgenError`."""
        if not self.autostart:
            self.get_logger().info("waiting for a lifecycle manager (autostart is false)")
            return
        for trigger in (self.trigger_configure, self.trigger_activate):
            if trigger() != SUCCESS:
                raise AvgenError(self._failure or f"{trigger.__name__.removeprefix('trigger_')} failed")

    def destroy_node(self) -> None:
        if self._faults is not None:  # on stderr: the context may be shut down already
            print(f"{self.get_name()}: {faults.ENV}: {self._faults.summary()}", file=sys.stderr, flush=True)
        try:
            super().destroy_node()
        finally:
            # rclpy's LifecycleNode leaves its state machine alive, and the machine holds the rcl
            # node: the node (and its lifecycle services) then stay in the ROS graph until the
            # process exits, and `ros2 lifecycle get` waits on a node nobody answers for (Jazzy's
            # rclpy). Once it is destroyed, reading its state would dereference a null pointer.
            self._destroyed = True
            self._state_machine.destroy_when_not_in_use()

    # -- diagnostics ------------------------------------------------------------------------------
    def _report(self) -> None:
        try:
            self.endpoints.check()  # peers with incompatible QoS or types, once per report
        except RCLError:  # the context is shutting down
            return
        except Exception as exc:  # a graph query that failed: the report goes out all the same
            self.warn(f"peer check failed: {exc!r}")
        state = self._state_machine.current_state[1]
        try:
            extra = self.diagnostic_values() if self.is_active else {}
        except Exception as exc:  # diagnostics must never take the node down
            extra = {"diagnostics error": repr(exc)}
        r = self.health.report(time.monotonic(), state, self._failure, extra)
        status = DiagnosticStatus(
            level=bytes([r.level]),
            name=self.get_fully_qualified_name(),
            message=r.message,
            hardware_id="avgen",
            values=[KeyValue(key=k, value=v) for k, v in r.values.items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = Clock().now().to_msg()
        self._diagnostics.publish(msg)

    # -- heartbeat --------------------------------------------------------------------------------
    def _beat(self) -> None:
        msg = Heartbeat(node=self.get_fully_qualified_name(), state=self.state_id, sequence=self._sequence)
        msg.header.stamp = Clock().now().to_msg()
        msg.message = self._failure
        self._sequence += 1
        self._heartbeat.publish(msg)
