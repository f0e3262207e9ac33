"""Lifecycle nodes over the lifecycle_msgs services, as ros2lifecycle uses them.

A lifecycle node is a node that offers ``<node>/get_state`` (lifecycle_msgs/srv/GetState). Its
services are discovered a moment after the node itself, so the listings wait (bounded) until
every node's services are known, and a verb for one node waits until that node's service is.
The listings work on either graph of ``graphview.open_graph`` (the daemon's, or a ``CliNode``);
the service calls need a ``CliNode``. Nothing but the service calls imports rclpy.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState

from avgen_ros2cli.api.graphview import HIDDEN_NODE_PREFIX, GraphQueries, NodeName, absolute_name
from avgen_ros2cli.api.options import LOOKUP_TIMEOUT

if TYPE_CHECKING:
    from avgen_ros2cli.api.graph import CliNode

SERVICE_TIMEOUT = 5.0  # the most a query (state, transitions) waits for its service and answer
GET_STATE_TYPE = "lifecycle_msgs/srv/GetState"


def _lifecycle_nodes(graph: GraphQueries, include_hidden: bool) -> list[NodeName]:
    services = dict(graph.service_names_and_types(include_hidden=True))
    nodes = graph.node_names(include_hidden)
    return [n for n in nodes if GET_STATE_TYPE in services.get(f"{n.full_name}/get_state", [])]


def _prefix(node: NodeName) -> str:
    return node.full_name.rstrip("/") + "/"


def lifecycle_nodes(graph: GraphQueries, include_hidden: bool, args: argparse.Namespace) -> list[NodeName]:
    """The lifecycle nodes of the graph, sorted, once it is discovered (``graph.discover``: the
    daemon's graph at once, else until the graph has settled, or exactly ``--spin-time``).

    Then waits (at most LOOKUP_TIMEOUT) until every visible node has some service, so a node
    discovered just before the answer is not left out for want of its services (the command
    nodes of other ``ros2`` calls, hidden and without services, are not waited for).
    """
    graph.discover(args)

    def services_known() -> bool:
        services = graph.service_names()
        nodes = [n for n in graph.node_names() if not n.name.startswith(HIDDEN_NODE_PREFIX)]
        return all(any(s.startswith(_prefix(n)) for s in services) for n in nodes)

    graph.spin_until(services_known, LOOKUP_TIMEOUT)
    return sorted(set(_lifecycle_nodes(graph, include_hidden)), key=lambda n: n.full_name)


def find_lifecycle_node(cli: CliNode, node_name: str, include_hidden: bool, timeout: float) -> str:
    """The full name of the lifecycle node ``node_name`` once discovered; RuntimeError('Node not
    found') as ros2lifecycle, also for a node that is not a lifecycle node."""
    full_name = absolute_name(node_name)
    found = cli.spin_until(
        lambda: any(n.full_name == full_name for n in _lifecycle_nodes(cli, include_hidden)), timeout
    )
    if not found:
        raise RuntimeError("Node not found")
    return full_name


def get_state(cli: CliNode, node: str) -> Any:
    """The node's current lifecycle_msgs/msg/State."""
    return cli.call(GetState, f"{node}/get_state", GetState.Request(), SERVICE_TIMEOUT).current_state


def get_transitions(cli: CliNode, node: str, all_transitions: bool = False) -> list[Any]:
    """The TransitionDescriptions available from the current state (all of them with ``all_transitions``)."""
    service = "get_transition_graph" if all_transitions else "get_available_transitions"
    request = GetAvailableTransitions.Request()
    return list(cli.call(GetAvailableTransitions, f"{node}/{service}", request, SERVICE_TIMEOUT).available_transitions)


def describe(description: Any) -> str:
    """A TransitionDescription as ``ros2 lifecycle list`` prints it."""
    t = description.transition
    return f"- {t.label} [{t.id}]\n\tStart: {description.start_state.label}\n\tGoal: {description.goal_state.label}"


def find_transition(descriptions: list[Any], requested: str) -> Transition:
    """The available transition whose label (first) or id is ``requested``; RuntimeError listing
    the available ones otherwise (ros2lifecycle's message)."""
    transitions = [d.transition for d in descriptions]
    for transition in transitions:
        if transition.label == requested:
            return transition
    for transition in transitions:
        if str(transition.id) == requested:
            return transition
    raise RuntimeError(
        "Unknown transition requested, available ones are:" + "".join(f"\n- {t.label} [{t.id}]" for t in transitions)
    )


def change_state(cli: CliNode, node: str, transition: Transition, timeout: float | None) -> bool:
    """Trigger ``transition``; whether the node reports success. The node answers once its
    transition callback has returned (configure may load checkpoints): ``timeout`` None waits as
    long as that takes, as ros2cli (Ctrl-C still ends the wait)."""
    service = f"{node}/change_state"
    client = cli.node.create_client(ChangeState, service)
    try:
        if not cli.spin_until(client.service_is_ready, SERVICE_TIMEOUT):
            raise RuntimeError("Wait for service timed out")
        future = client.call_async(ChangeState.Request(transition=transition))
        if not cli.spin_until(future.done, timeout):
            raise RuntimeError(f"Exception while calling service of node '{node}': no response within {timeout:g} s")
        if future.exception() is not None:
            raise RuntimeError(f"Exception while calling service of node '{node}': {future.exception()}")
        return bool(future.result().success)
    finally:
        cli.node.destroy_client(client)
