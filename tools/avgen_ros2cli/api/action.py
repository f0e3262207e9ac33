"""Actions in the graph, action types from names, and ``ros2 action send_goal``, as ros2action.

rosidl_runtime_py is not among the PyPI ROS wheels: ``get_action`` is its counterpart of
``messages.get_message``. Every wait is bounded or ends on Ctrl-C: ``send_goal`` waits for its
server as long as ros2cli does (forever) unless ``--server-timeout`` limits it, and a Ctrl-C while
a goal is pending or running cancels the goal before the command exits, as ros2cli's does.
"""

from __future__ import annotations

import argparse
import importlib
import signal
from typing import Any

from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.action.graph import (
    get_action_client_names_and_types_by_node,
    get_action_server_names_and_types_by_node,
)

from avgen_ros2cli.api.graph import NODE_NAME_PREFIX, CliNode
from avgen_ros2cli.api.messages import SetFieldError, message_to_yaml, new_message, set_message_fields
from avgen_ros2cli.api.options import lookup_timeout

CANCEL_TIMEOUT = 10.0  # the most a Ctrl-C waits for the server to answer the cancel request

STATUS_NAMES = {
    GoalStatus.STATUS_ACCEPTED: "ACCEPTED",
    GoalStatus.STATUS_EXECUTING: "EXECUTING",
    GoalStatus.STATUS_CANCELING: "CANCELING",
    GoalStatus.STATUS_SUCCEEDED: "SUCCEEDED",
    GoalStatus.STATUS_CANCELED: "CANCELED",
    GoalStatus.STATUS_ABORTED: "ABORTED",
}
_TERMINAL = {GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_ABORTED}


def status_name(status: int) -> str:
    return STATUS_NAMES.get(status, "UNKNOWN")


def get_action(identifier: str) -> Any:
    """The action class of ``pkg/action/Name`` (or ``pkg/Name``).

    Raises ValueError, ModuleNotFoundError or AttributeError for names that are malformed, name
    no interface package, or no action in it, as rosidl_runtime_py's ``get_action`` does.
    """
    parts = identifier.split("/")
    if len(parts) == 2:
        parts = [parts[0], "action", parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != "action":
        raise ValueError(f"Expected the full name of an action, got '{identifier}'")
    module = importlib.import_module(f"{parts[0]}.{parts[1]}")
    cls = getattr(module, parts[2])
    if not all(hasattr(cls, part) for part in ("Goal", "Result", "Feedback", "Impl")):
        raise AttributeError(f"'{identifier}' is not an action")
    return cls


# -- graph ------------------------------------------------------------------------------------


def clients_and_servers(cli: CliNode, action: str) -> tuple[list[tuple[str, list[str]]], list[tuple[str, list[str]]]]:
    """(node, types) of every action client and server of ``action`` (a fully qualified name)."""
    clients, servers = [], []
    for node in cli.node_names(include_hidden=True):
        try:
            node_clients = get_action_client_names_and_types_by_node(cli.node, node.name, node.namespace)
            node_servers = get_action_server_names_and_types_by_node(cli.node, node.name, node.namespace)
        except Exception:  # the node left the graph between the two queries
            continue
        clients += [(node.full_name, list(t)) for n, t in node_clients if n == action]
        servers += [(node.full_name, list(t)) for n, t in node_servers if n == action]
    return sorted(clients), sorted(servers)


def action_types(args: argparse.Namespace) -> list[str] | None:
    """The types of ``args.action_name`` once discovered (None after the lookup timeout)."""
    with CliNode(args) as cli:
        action = cli.expand_topic(args.action_name)
        found: list[str] | None = None

        def discovered() -> bool:
            nonlocal found
            found = next((t for n, t in cli.action_names_and_types() if n == action), None)
            return found is not None

        cli.spin_until(discovered, lookup_timeout(args))
        return found


def info(args: argparse.Namespace) -> None:
    """``ros2 action info``: the clients and servers of one action, with ros2cli's layout."""
    with CliNode(args) as cli:
        action = cli.expand_topic(args.action_name)
        # An endpoint's node is known a moment after the endpoint: wait (bounded) for a node that
        # has the action, then give the others the spin time. An unknown action prints zero counts.
        if cli.spin_until(lambda: any(clients_and_servers(cli, action)), lookup_timeout(args)):
            cli.settle()
        clients, servers = clients_and_servers(cli, action)
    print(f"Action: {args.action_name}")
    for label, endpoints in (("Action clients", clients), ("Action servers", servers)):
        print(f"{label}: {len(endpoints)}")
        if args.count:
            continue
        for node, types in endpoints:
            print(f"    {node} [{', '.join(types)}]" if args.show_types else f"    {node}")


# -- send_goal --------------------------------------------------------------------------------


class _Interrupt:
    """While active, Ctrl-C sets a flag instead of raising, so the goal can still be cancelled."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def __enter__(self) -> _Interrupt:
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.requested = True

    def restore(self) -> None:
        """Back to the previous handler: a second Ctrl-C (while cancelling) aborts at once."""
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def __exit__(self, *exc: object) -> None:
        self.restore()


def _print_feedback(feedback: Any) -> None:
    print(f"Feedback:\n    {message_to_yaml(feedback.feedback)}", flush=True)


def _cancel(cli: CliNode, goal_handle: Any) -> str | None:
    """Cancel a goal that is still active; None, or the error in ros2cli's words."""
    if goal_handle.status in _TERMINAL:
        return None
    print("Canceling goal...", flush=True)
    future = goal_handle.cancel_goal_async()
    if not cli.spin_until(future.done, CANCEL_TIMEOUT):
        return f"Exception while canceling goal: no response within {CANCEL_TIMEOUT:g} s"
    response = future.result()
    if response is None:
        return f"Exception while canceling goal: {future.exception()!r}"
    if len(response.goals_canceling) == 0:
        return "Failed to cancel goal"
    if len(response.goals_canceling) > 1:
        return "More than one goal canceled"
    if response.goals_canceling[0].goal_id != goal_handle.goal_id:
        return "Canceled goal with incorrect goal ID"
    print("Goal canceled.", flush=True)
    return None


def send_goal(args: argparse.Namespace, goal_text: str) -> int | str | None:
    """``ros2 action send_goal``: send one goal, print its feedback and result (ros2cli's format)."""
    from avgen_ros2cli.api.topic import parse_values

    try:
        action_type = get_action(args.action_type)
    except (AttributeError, ModuleNotFoundError, ValueError):
        raise RuntimeError("The passed action type is invalid") from None
    values = parse_values(goal_text)
    goal = new_message(action_type.Goal)
    try:
        stamp_setters = set_message_fields(goal, values, expand_header_auto=True, expand_time_now=True)
    except SetFieldError as exc:
        return f"Failed to populate message fields: {exc}"

    node_name = f"{NODE_NAME_PREFIX}_send_goal_{args.action_type.replace('/', '_')}"
    with CliNode(args, node_name=node_name) as cli, _Interrupt() as interrupt:
        action = cli.expand_topic(args.action_name)
        client = ActionClient(cli.node, action_type, action)
        try:
            print("Waiting for an action server to become available...", flush=True)
            ready = cli.spin_until(lambda: client.server_is_ready() or interrupt.requested, args.server_timeout)
            if interrupt.requested:
                return int(signal.SIGINT)
            if not ready:
                return f"Timed out after {args.server_timeout:g} s waiting for an action server for '{action}'"

            stamp = cli.node.get_clock().now().to_msg()
            for setter in stamp_setters:
                setter(stamp)
            print(f"Sending goal:\n     {message_to_yaml(goal)}", flush=True)
            goal_future = client.send_goal_async(goal, _print_feedback if args.feedback else None)
            cli.spin_until(lambda: goal_future.done() or interrupt.requested, None)
            if not goal_future.done():  # Ctrl-C before the answer: a goal accepted now is still cancelled
                interrupt.restore()
                cli.spin_until(goal_future.done, CANCEL_TIMEOUT)
            goal_handle = goal_future.result() if goal_future.done() else None
            if goal_handle is None:
                if interrupt.requested:
                    return int(signal.SIGINT)
                raise RuntimeError(f"Exception while sending goal: {goal_future.exception()!r}")
            if not goal_handle.accepted:
                print("Goal was rejected.", flush=True)
                return int(signal.SIGINT) if interrupt.requested else None
            if not interrupt.requested:
                print(f"Goal accepted with ID: {bytes(goal_handle.goal_id.uuid).hex()}\n", flush=True)
                result_future = goal_handle.get_result_async()
                cli.spin_until(lambda: result_future.done() or interrupt.requested, None)
                if result_future.done():
                    result = result_future.result()
                    if result is None:
                        raise RuntimeError(f"Exception while getting result: {result_future.exception()!r}")
                    print(f"Result:\n    {message_to_yaml(result.result)}", flush=True)
                    print(f"Goal finished with status: {status_name(result.status)}", flush=True)
                    return None
            interrupt.restore()
            error = _cancel(cli, goal_handle)
            return int(signal.SIGINT) if error is None else error
        finally:
            client.destroy()
