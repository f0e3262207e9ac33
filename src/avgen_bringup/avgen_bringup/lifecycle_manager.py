"""Bringing the node graph up through lifecycle transitions and keeping it up (as Nav2's
lifecycle_manager with its bonds).

:class:`LifecycleManager` is the client side: it configures every node in the given order, then
activates them in the same order, waiting on each transition's answer (``<node>/change_state``),
and listens to the nodes' heartbeats (``/avgen/heartbeat``, avgen_ros.lifecycle). A transition
that fails says why: the node puts the reason into its heartbeat. :class:`ManagedGraph` adds the
processes (:class:`~avgen_bringup.supervisor.Supervisor`): a node that dies is started again and
brought back to active; an active node whose heartbeats stop for ``bond_timeout`` seconds (its
executor is stuck) is killed and restarted the same way. The nodes must be started with
``autostart:=false`` (the graph's node specs do that).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node

from avgen_bringup.supervisor import Supervisor
from avgen_common.errors import AvgenError
from avgen_msgs.msg import Heartbeat
from avgen_ros import qos
from avgen_ros.lifecycle import HEARTBEAT_TOPIC

log = logging.getLogger("avgen.lifecycle")

STATE_LABELS = {
    State.PRIMARY_STATE_UNKNOWN: "unknown",
    State.PRIMARY_STATE_UNCONFIGURED: "unconfigured",
    State.PRIMARY_STATE_INACTIVE: "inactive",
    State.PRIMARY_STATE_ACTIVE: "active",
    State.PRIMARY_STATE_FINALIZED: "finalized",
}

GOAL_STATES = {
    Transition.TRANSITION_CONFIGURE: State.PRIMARY_STATE_INACTIVE,
    Transition.TRANSITION_ACTIVATE: State.PRIMARY_STATE_ACTIVE,
    Transition.TRANSITION_DEACTIVATE: State.PRIMARY_STATE_INACTIVE,
    Transition.TRANSITION_CLEANUP: State.PRIMARY_STATE_UNCONFIGURED,
}

SpinUntil = Callable[[Callable[[], bool], float], bool]


class LifecycleError(AvgenError):
    """A node could not be brought up: the message names the node, the transition and why."""


@dataclass
class _Beat:
    received: float  # time.monotonic() of arrival
    state: int
    sequence: int
    message: str


class LifecycleManager:
    """Lifecycle transitions and heartbeats of the nodes ``names`` (without leading slash), in
    bring-up order. ``spin_until(condition, timeout)`` spins ``node``'s executor."""

    def __init__(
        self,
        node: Node,
        names: list[str],
        spin_until: SpinUntil,
        transition_timeout: float = 60.0,
        bond_timeout: float = 4.0,
    ) -> None:
        self.node = node
        self.names = list(names)
        self.spin_until = spin_until
        self.transition_timeout = transition_timeout
        self.bond_timeout = bond_timeout
        self._change: dict = {}
        self._get: dict = {}
        for n in self.names:
            self._clients(n)
        self.beats: dict[str, _Beat] = {}
        self._checked: float | None = None  # when unresponsive() last looked
        node.create_subscription(Heartbeat, HEARTBEAT_TOPIC, self._on_heartbeat, qos.HEARTBEAT)

    def _on_heartbeat(self, msg: Heartbeat) -> None:
        name = msg.node.lstrip("/")
        if name in self._change:
            self.beats[name] = _Beat(time.monotonic(), int(msg.state), int(msg.sequence), msg.message)

    # -- queries ----------------------------------------------------------------------------------
    def ready(self, name: str) -> bool:
        """Whether the node's lifecycle services are discovered."""
        return self._change[name].service_is_ready() and self._get[name].service_is_ready()

    def state(self, name: str, timeout: float = 10.0) -> int:
        """The node's current state id (lifecycle_msgs/State), asked over its get_state service
        (again every 2 s: right after discovery a response can be lost)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            future = self._get[name].call_async(GetState.Request())
            if self.spin_until(future.done, min(2.0, max(0.0, deadline - time.monotonic()))) and future.result():
                return int(future.result().current_state.id)
        raise LifecycleError(f"{name}: no answer from /{name}/get_state within {timeout:.0f} s")

    def unresponsive(self, now: float | None = None) -> list[str]:
        """Nodes last heard active whose heartbeats stopped ``bond_timeout`` seconds ago.

        Only while the manager itself was listening: if it was not asked for so long that its
        executor may not have run (a caller busy elsewhere), the old heartbeats say nothing about
        the nodes, and they get a new ``bond_timeout`` from now."""
        now = time.monotonic() if now is None else now
        if self._checked is None or now - self._checked > self.bond_timeout / 2:
            for beat in self.beats.values():
                beat.received = max(beat.received, now)
        self._checked = now
        return [
            n
            for n, b in self.beats.items()
            if b.state == State.PRIMARY_STATE_ACTIVE and now - b.received > self.bond_timeout
        ]

    def _clients(self, name: str) -> None:
        """(New) service clients of the node's lifecycle services."""
        for clients in (self._change, self._get):
            if name in clients:
                self.node.destroy_client(clients[name])
        self._change[name] = self.node.create_client(ChangeState, f"/{name}/change_state")
        self._get[name] = self.node.create_client(GetState, f"/{name}/get_state")

    def forget(self, name: str) -> None:
        """The node's process is gone: its last heartbeat says nothing any more, and its service
        clients are made anew (a client matched to the dead server was seen to leave the new
        one's answers unheard)."""
        self.beats.pop(name, None)
        self._clients(name)

    # -- transitions ------------------------------------------------------------------------------
    def _why(self, name: str, since: float) -> str:
        """The reason the node gave in a heartbeat after ``since``, waiting briefly for one."""
        self.spin_until(lambda: name in self.beats and self.beats[name].received > since, 2.0)
        beat = self.beats.get(name)
        return beat.message if beat is not None and beat.message else "no reason given (see the node's log)"

    def transition(self, name: str, transition: int, label: str) -> None:
        """One transition, waited on; a refusal raises LifecycleError with the node's reason. The
        node's heartbeats confirm the new state too (a service response can be lost while
        discovery completes; sending the request again would ask for a second transition)."""
        sent = time.monotonic()
        target = GOAL_STATES[transition]
        future = self._change[name].call_async(ChangeState.Request(transition=Transition(id=transition)))

        def reached() -> bool:
            beat = self.beats.get(name)
            return beat is not None and beat.received > sent and beat.state == target

        if not self.spin_until(lambda: future.done() or reached(), self.transition_timeout):
            raise LifecycleError(f"{name}: {label} did not answer within {self.transition_timeout:.0f} s")
        if future.done() and future.result() is not None and not future.result().success:
            raise LifecycleError(f"{name}: {label} failed: {self._why(name, sent)}")

    def wait_ready(self, names: list[str], timeout: float) -> None:
        """Until the nodes' lifecycle services are discovered and each has sent a heartbeat."""

        def up(n: str) -> bool:
            return self.ready(n) and n in self.beats

        if not self.spin_until(lambda: all(up(n) for n in names), timeout):
            missing = [n for n in names if not up(n)]
            raise LifecycleError(f"no lifecycle services or heartbeat of {', '.join(missing)} within {timeout:.0f} s")

    def bring_up(self, name: str, timeout: float = 30.0) -> None:
        """From whatever state the node is in to active."""
        self.wait_ready([name], timeout)
        state = self.state(name)
        if state == State.PRIMARY_STATE_UNCONFIGURED:
            self.transition(name, Transition.TRANSITION_CONFIGURE, "configure")
            state = State.PRIMARY_STATE_INACTIVE
        if state == State.PRIMARY_STATE_INACTIVE:
            self.transition(name, Transition.TRANSITION_ACTIVATE, "activate")
        elif state != State.PRIMARY_STATE_ACTIVE:
            raise LifecycleError(f"{name}: cannot be activated from state {STATE_LABELS.get(state, state)}")

    def startup(self, timeout: float = 60.0) -> None:
        """Configure every node in order, then activate every node in order (as Nav2's manager)."""
        self.wait_ready(self.names, timeout)
        states = {n: self.state(n) for n in self.names}
        for n in self.names:
            if states[n] == State.PRIMARY_STATE_UNCONFIGURED:
                self.transition(n, Transition.TRANSITION_CONFIGURE, "configure")
                states[n] = State.PRIMARY_STATE_INACTIVE
        for n in self.names:
            if states[n] == State.PRIMARY_STATE_INACTIVE:
                self.transition(n, Transition.TRANSITION_ACTIVATE, "activate")
            elif states[n] != State.PRIMARY_STATE_ACTIVE:
                raise LifecycleError(f"{n}: cannot be activated from state {STATE_LABELS.get(states[n], states[n])}")

    def shutdown(self, timeout: float = 5.0) -> None:
        """Deactivate in reverse order (best effort: a node that is gone is skipped)."""
        for n in reversed(self.names):
            if not self.ready(n):
                continue
            future = self._change[n].call_async(
                ChangeState.Request(transition=Transition(id=Transition.TRANSITION_DEACTIVATE))
            )
            self.spin_until(future.done, timeout)


class ManagedGraph:
    """The node processes under a lifecycle manager: up in order, kept up, stopped in order."""

    MAX_TRIES = 3  # bring-up attempts of a restarted node before it is reported

    def __init__(self, supervisor: Supervisor, manager: LifecycleManager) -> None:
        self.supervisor = supervisor
        self.manager = manager
        self.events: list[str] = []
        self._down: dict[str, int] = {}  # restarted processes to bring back to active -> tries

    def start(self, timeout: float = 60.0) -> None:
        self.supervisor.start()
        self.manager.startup(timeout)

    def poll(self) -> list[str]:
        """Restart dead or silent nodes and re-activate restarted ones; returns new events."""
        own: list[str] = []
        for name in self.manager.unresponsive():
            self.manager.forget(name)
            if self.supervisor.kill(name):
                own.append(f"{name}: no heartbeat for {self.manager.bond_timeout:.0f} s; killed")
        restarts = self.supervisor.poll()
        for e in restarts:
            name, _, what = e.partition(": ")
            self.manager.forget(name)  # its process is gone or new: old heartbeats say nothing
            if what.startswith("restarted"):
                self._down[name] = 0
        for name in sorted(self._down):
            # The new process heartbeats once it spins: its lifecycle services are up then.
            if name not in self.manager.beats or self.supervisor.pid(name) is None:
                continue
            try:
                self.manager.bring_up(name)
            except LifecycleError as exc:
                self._down[name] += 1
                if self._down[name] < self.MAX_TRIES:
                    continue
                own.append(f"{name}: could not be re-activated: {exc}")
            else:
                own.append(f"{name}: re-activated")
            del self._down[name]
        for e in own:
            log.warning(e)
        self.events += restarts + own
        return restarts + own

    def settled(self) -> bool:
        """Whether every node's process runs and none waits to be re-activated (an episode sent
        now finds the whole graph; one sent while a node restarts would fail for no reason)."""
        return not self._down and all(self.supervisor.pid(n) is not None for n in self.manager.names)

    def stop(self) -> None:
        try:
            self.manager.shutdown()
        finally:
            self.supervisor.stop()
