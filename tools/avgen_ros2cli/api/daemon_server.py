"""The ``ros2`` daemon: one hidden node that stays discovered, answering graph queries.

Started by ``avgen_ros2cli.api.daemon.spawn`` (``ros2 daemon start``, or any list / info verb
without ``--no-daemon``), which binds the Unix socket and passes it on with ``--fd``; the other
arguments name the socket and, as ros2cli's daemon does, show the domain id and RMW
implementation in the process list. The node (``_ros2cli_daemon_<domain>_<hex>``) is created at
once; requests that arrive before its graph has settled (``GraphSettler``) wait in a queue and
are answered when it has, except ``status`` and ``shutdown``. The daemon exits on ``shutdown``
(``ros2 daemon stop``), SIGINT / SIGTERM, after ``--timeout`` s without a request (2 h, as
ros2cli's), after ``--alone-timeout`` s without a request while no other node is in the graph
(10 min), or when its socket file is removed or replaced. Its output (lines of what it did)
goes to ``<socket>.log``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import select
import signal
import socket
import sys
import time
import uuid
from collections.abc import Callable
from typing import Any

from avgen_ros2cli.api.daemon import ALONE_TIMEOUT, IDLE_TIMEOUT, daemon_key, domain_id
from avgen_ros2cli.api.options import SETTLE_STEP

STARTED = time.monotonic()
IMMEDIATE = {"status", "shutdown"}  # answered while the graph is still settling
READ_TIMEOUT = 2.0  # the most the daemon waits for a connected client's request line


def log(text: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {text}", flush=True)


class Daemon:
    def __init__(self, args: argparse.Namespace) -> None:
        from avgen_ros2cli.api.graph import CliNode, GraphSettler, graph_snapshot

        self.args = args
        self.listener = socket.socket(fileno=args.fd)
        self.listener.setblocking(False)
        self.inode = os.stat(args.socket).st_ino
        self.stop_reason: str | None = None
        self.cli = CliNode(node_name=f"_ros2cli_daemon_{args.ros_domain_id}_{uuid.uuid4().hex}")
        self.settler = GraphSettler(self.cli.node, self.cli.started)
        self.last_step = time.monotonic()
        self.last_request = time.monotonic()
        self.alone_since: float | None = None
        self.pending: list[tuple[socket.socket, list]] = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._signalled)
        cli = self.cli
        self.methods: dict[str, Callable[..., Any]] = {
            "ping": self._ping,
            "status": self._status,
            "shutdown": self._shutdown,
            "signature": lambda: str(hash(graph_snapshot(cli.node))),
            "get_node_names_and_namespaces": self._node_names_and_namespaces,
            "get_topic_names_and_types": cli.node.get_topic_names_and_types,
            "get_service_names_and_types": cli.node.get_service_names_and_types,
            "get_action_names_and_types": self._action_names_and_types,
            "count_publishers": cli.node.count_publishers,
            "count_subscribers": cli.node.count_subscribers,
            "endpoints": cli.endpoints,
            "names_and_types_by_node": cli.names_and_types_by_node,
            "expand_topic": cli.expand_topic,
        }

    def _signalled(self, signum: int, frame: object) -> None:
        self.stop_reason = f"{signal.Signals(signum).name} received"

    def _ping(self) -> dict:
        return {
            "pid": os.getpid(),
            "node": self.cli.node.get_fully_qualified_name(),
            "settled_after": self.settler.settled_after,
            "key": daemon_key(),
        }

    def _status(self) -> dict:
        return {"pid": os.getpid(), "settled": self.settler.settled_after is not None}

    def _shutdown(self) -> None:
        self.stop_reason = "Remote shutdown requested"

    def _node_names_and_namespaces(self) -> list[tuple[str, str]]:
        """The graph's nodes, without ghosts: a node whose participant has gone but whose name
        stayed in the graph cache (a late ros_discovery_info sample, processed after the
        participant's removal, adds it back; ros2cli's daemon shows such nodes until it is
        restarted). A ghost has no publisher, subscription, service or client left."""
        node = self.cli.node
        names = []
        for name, namespace in node.get_node_names_and_namespaces():
            try:
                alive = any(
                    get(name, namespace)
                    for get in (
                        node.get_publisher_names_and_types_by_node,
                        node.get_subscriber_names_and_types_by_node,
                        node.get_service_names_and_types_by_node,
                        node.get_client_names_and_types_by_node,
                    )
                )
            except Exception:  # NodeNameNonExistentError: gone meanwhile
                alive = False
            if alive:
                names.append((name, namespace))
        return names

    def _action_names_and_types(self) -> list:
        from rclpy.action import get_action_names_and_types

        return get_action_names_and_types(self.cli.node)

    # -- serving ---------------------------------------------------------------------------

    def _read(self, conn: socket.socket) -> list | None:
        conn.setblocking(True)
        conn.settimeout(READ_TIMEOUT)
        data = b""
        try:
            while not data.endswith(b"\n"):
                chunk = conn.recv(1 << 16)
                if not chunk:
                    break
                data += chunk
            calls = json.loads(data)
        except (OSError, ValueError):
            return None
        ok = isinstance(calls, list) and all(
            isinstance(c, list) and len(c) == 2 and isinstance(c[0], str) and isinstance(c[1], list) for c in calls
        )
        return calls if ok else None

    def _answer(self, conn: socket.socket, calls: list) -> None:
        answers = []
        for method, args in calls:
            function = self.methods.get(method)
            try:
                if function is None:
                    raise RuntimeError(f"unknown method {method!r}")
                answers.append({"ok": function(*args)})
            except Exception as exc:  # the message goes to the client, as ros2cli's XML-RPC faults
                answers.append({"error": str(exc) or type(exc).__name__})
            if self.args.debug:
                log(f"{method}({', '.join(map(repr, args))}) -> {answers[-1]}")
        try:
            conn.settimeout(READ_TIMEOUT)
            conn.sendall(json.dumps(answers).encode() + b"\n")
        except OSError:
            pass  # the client went away
        finally:
            conn.close()

    def _accept(self) -> None:
        try:
            conn, _ = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        self.last_request = time.monotonic()
        calls = self._read(conn)
        if calls is None:
            conn.close()
        elif self.settler.settled_after is not None or all(m in IMMEDIATE for m, _ in calls):
            self._answer(conn, calls)
        else:
            self.pending.append((conn, calls))

    def _alone(self, now: float) -> float:
        """For how long no node but this one has been in the graph (0: there are others)."""
        own = (self.cli.node.get_name(), self.cli.node.get_namespace())
        if any(n != own for n in self._node_names_and_namespaces()):
            self.alone_since = None
            return 0.0
        if self.alone_since is None:
            self.alone_since = now
        return now - self.alone_since

    def _socket_is_ours(self) -> bool:
        try:
            return os.stat(self.args.socket).st_ino == self.inode
        except OSError:
            return False

    def serve(self) -> None:
        log(
            f"serving {self.args.socket} as {self.cli.node.get_fully_qualified_name()} for {daemon_key()} "
            f"(node up {self.cli.started - STARTED:.2f} s after the daemon started)"
        )
        while self.stop_reason is None:
            settled = self.settler.settled_after is not None
            ready, _, _ = select.select([self.listener], [], [], 0.5 if settled else SETTLE_STEP)
            if ready:
                self._accept()
            now = time.monotonic()
            if not settled and now - self.last_step >= SETTLE_STEP:
                self.last_step = now
                if self.settler.step():
                    log(self.settler.describe())
                    for conn, calls in self.pending:
                        self._answer(conn, calls)
                    self.pending.clear()
            if settled and now - self.last_request > self.args.timeout:
                self.stop_reason = "Shutdown due to timeout"
            elif (
                settled
                and self._alone(now) > self.args.alone_timeout
                and now - self.last_request > self.args.alone_timeout
            ):
                self.stop_reason = f"Shutdown: alone in the graph for {self.args.alone_timeout:g} s"
            elif not self._socket_is_ours():
                self.stop_reason = "Shutdown: the socket file was removed or replaced"

    def close(self) -> None:
        log(self.stop_reason or "stopping")
        for conn, _ in self.pending:
            conn.close()
        if self._socket_is_ours():
            with contextlib.suppress(OSError):
                os.unlink(self.args.socket)
        self.listener.close()
        self.cli.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m avgen_ros2cli.api.daemon_server", description=__doc__)
    parser.add_argument("--fd", type=int, required=True, help="the bound, listening Unix socket")
    parser.add_argument("--socket", required=True, help="the socket's path")
    parser.add_argument("--ros-domain-id", metavar="N", type=int, required=True)
    parser.add_argument("--rmw-implementation", default="")
    parser.add_argument("--timeout", metavar="N", type=float, default=IDLE_TIMEOUT, help="idle seconds before exiting")
    parser.add_argument(
        "--alone-timeout", metavar="N", type=float, default=ALONE_TIMEOUT, help="idle seconds alone before exiting"
    )
    parser.add_argument("--debug", action="store_true", help="log every call")
    args = parser.parse_args(argv)
    # the arguments are only passed for visibility in e.g. the process list (as ros2cli's)
    if args.ros_domain_id != domain_id():
        log(f"--ros-domain-id {args.ros_domain_id} does not match ROS_DOMAIN_ID={domain_id()}")
        return 1
    import rclpy

    actual = rclpy.get_rmw_implementation_identifier()
    if args.rmw_implementation and args.rmw_implementation != actual:
        log(f"--rmw-implementation {args.rmw_implementation} does not match the loaded {actual}")
        return 1
    server = Daemon(args)
    try:
        server.serve()
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
