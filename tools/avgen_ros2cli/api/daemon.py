"""The ``ros2`` daemon's client side: where it listens, starting, asking and stopping it. No rclpy.

The daemon (``avgen_ros2cli.api.daemon_server``) is a background process holding one hidden node
that stays discovered, so the list and info verbs get the whole graph at once instead of
discovering it again in every command. It listens on a Unix socket in a per-user runtime
directory (``$AVGEN_ROS2_DAEMON_DIR``, else ``$XDG_RUNTIME_DIR/avgen_ros2cli``, else
``/tmp/avgen_ros2cli-<uid>``, mode 0700), one socket per ROS_DOMAIN_ID and discovery settings
(``domain<N>-<hash of RMW_IMPLEMENTATION, ROS_LOCALHOST_ONLY, ...>.sock``), as ros2cli's daemon
has one XML-RPC port per domain id.

Protocol: one connection per request; the request is one line of JSON, a list of
``[method, [args...]]`` calls; the answer is one line of JSON, a list with ``{"ok": result}`` or
``{"error": message}`` per call. The daemon answers graph queries only once its graph has
settled, so a client that starts it simply waits for the first answer.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

IDLE_TIMEOUT = 2 * 60 * 60  # the daemon exits after this many seconds without a request (ros2cli's)
# ... and after this many seconds without a request while it is alone in the graph (not ros2cli's:
# a daemon that a test run started on its own domain id does not outlive the run by hours)
ALONE_TIMEOUT = 10 * 60
START_TIMEOUT = 30.0  # the most a command waits for a new daemon to settle and answer (startup + settle)
STOP_TIMEOUT = 10.0  # ros2cli's `daemon stop` timeout
REQUEST_TIMEOUT = 10.0  # the most one answer of a settled daemon may take
DIR_ENV = "AVGEN_ROS2_DAEMON_DIR"
# What decides which graph a node sees, besides ROS_DOMAIN_ID: a daemon per combination.
KEY_ENV = (
    "RMW_IMPLEMENTATION",
    "ROS_LOCALHOST_ONLY",
    "ROS_AUTOMATIC_DISCOVERY_RANGE",
    "ROS_STATIC_PEERS",
    "ROS_DISCOVERY_SERVER",
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    "FASTDDS_DEFAULT_PROFILES_FILE",
)
SERVER_MODULE = "avgen_ros2cli.api.daemon_server"


class DaemonUnavailable(Exception):
    """The daemon cannot be reached or started (the message says why)."""


def domain_id() -> int:
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    try:
        return int(text) if text else 0
    except ValueError:
        raise DaemonUnavailable(f"ROS_DOMAIN_ID is not an integer: {text!r}") from None


def daemon_key() -> dict[str, str]:
    """The environment that selects the graph: a daemon serves exactly one such key."""
    key = {"ROS_DOMAIN_ID": str(domain_id())}
    key.update({name: os.environ[name] for name in KEY_ENV if os.environ.get(name)})
    return key


def runtime_dir() -> Path:
    """The per-user directory of the daemons' sockets (created 0700); DaemonUnavailable if it
    cannot be created, or is not this user's alone."""
    explicit = os.environ.get(DIR_ENV)
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if explicit:
        base = Path(explicit)
    elif xdg and os.path.isdir(xdg) and os.access(xdg, os.W_OK | os.X_OK):
        base = Path(xdg) / "avgen_ros2cli"
    else:
        base = Path(tempfile.gettempdir()) / f"avgen_ros2cli-{os.getuid()}"
    try:
        base.mkdir(mode=0o700, parents=bool(explicit), exist_ok=True)
        info = base.stat()
    except OSError as exc:
        raise DaemonUnavailable(f"cannot use the runtime directory {base}: {exc.strerror or exc}") from None
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o022:
        raise DaemonUnavailable(f"the runtime directory {base} is not a directory of this user's alone")
    if not os.access(base, os.W_OK | os.X_OK):
        raise DaemonUnavailable(f"cannot use the runtime directory {base}: not writable")
    return base


def socket_path() -> Path:
    key = daemon_key()
    digest = hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:10]
    return runtime_dir() / f"domain{key['ROS_DOMAIN_ID']}-{digest}.sock"


def _connect(path: Path, timeout: float) -> socket.socket | None:
    """A connection to the daemon's socket, or None when no daemon listens there."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(timeout)
    try:
        sock.connect(str(path))
    except (FileNotFoundError, ConnectionRefusedError, ConnectionResetError):
        sock.close()
        return None
    except OSError as exc:
        sock.close()
        if exc.errno in (errno.ENOENT, errno.ECONNREFUSED, errno.ENOTSOCK):
            return None
        raise DaemonUnavailable(f"cannot connect to {path}: {exc.strerror or exc}") from None
    return sock


def listening(path: Path) -> bool:
    sock = _connect(path, 1.0)
    if sock is None:
        return False
    sock.close()
    return True


def request(path: Path, calls: list[tuple[str, list[Any]]], timeout: float = REQUEST_TIMEOUT) -> list[dict]:
    """Send the calls in one request; their answers. DaemonUnavailable when no daemon answers."""
    sock = _connect(path, timeout)
    if sock is None:
        raise DaemonUnavailable("the daemon is not running")
    try:
        sock.sendall(json.dumps([[m, list(a)] for m, a in calls]).encode() + b"\n")
        chunks = []
        deadline = time.monotonic() + timeout
        while chunk := sock.recv(1 << 16):
            chunks.append(chunk)
            sock.settimeout(max(0.01, deadline - time.monotonic()))
    except TimeoutError:
        raise DaemonUnavailable(f"the daemon did not answer within {timeout:g} s") from None
    except OSError as exc:
        raise DaemonUnavailable(f"the daemon closed the connection ({exc.strerror or exc})") from None
    finally:
        sock.close()
    try:
        answers = json.loads(b"".join(chunks))
    except ValueError:
        raise DaemonUnavailable("the daemon closed the connection without an answer") from None
    if not isinstance(answers, list) or len(answers) != len(calls):
        raise DaemonUnavailable("the daemon's answer does not match the request")
    return answers


def call(path: Path, method: str, *args: Any, timeout: float = REQUEST_TIMEOUT) -> Any:
    """One call; RuntimeError with the daemon's message when the call itself failed."""
    (answer,) = request(path, [(method, list(args))], timeout)
    if "error" in answer:
        raise RuntimeError(answer["error"])
    return answer["ok"]


def is_running() -> bool:
    try:
        return listening(socket_path())
    except DaemonUnavailable:
        return False


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock beside the socket: one spawner at a time checks for a stale socket."""
    with open(path.with_name(path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def spawn(timeout: float | None = START_TIMEOUT, debug: bool = False) -> bool:
    """Start the daemon unless one is running: True if this call started it, False if it was
    running. As ros2cli, the spawner binds the socket and hands it to the daemon process, so
    the socket is the mutex and requests made meanwhile wait in its backlog. With ``timeout``,
    wait (at most that long) until the daemon's graph has settled and it answers.
    DaemonUnavailable (with the reason) if it cannot be started."""
    path = socket_path()
    try:
        with _locked(path):
            if listening(path):
                return False
            with contextlib.suppress(FileNotFoundError):
                path.unlink()  # a daemon that was killed left its socket file behind
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                sock.bind(str(path))
                sock.listen(128)
                log = None if debug else open(path.with_name(path.name + ".log"), "w")  # noqa: SIM115
                cmd = [
                    sys.executable,
                    "-m",
                    SERVER_MODULE,
                    "--fd",
                    str(sock.fileno()),
                    "--socket",
                    str(path),
                    "--ros-domain-id",
                    str(domain_id()),
                    "--rmw-implementation",
                    os.environ.get("RMW_IMPLEMENTATION", ""),
                    "--timeout",
                    str(IDLE_TIMEOUT),
                    "--alone-timeout",
                    str(ALONE_TIMEOUT),
                ]
                if debug:
                    cmd.append("--debug")
                try:
                    proc = subprocess.Popen(
                        cmd,
                        pass_fds=(sock.fileno(),),
                        stdin=subprocess.DEVNULL,
                        stdout=log,
                        stderr=subprocess.STDOUT if log else None,
                        start_new_session=True,
                    )
                finally:
                    if log is not None:
                        log.close()
                path.with_name(path.name + ".pid").write_text(f"{proc.pid}\n")
            finally:
                sock.close()
    except OSError as exc:
        raise DaemonUnavailable(f"cannot start the daemon at {path}: {exc.strerror or exc}") from None
    if timeout is not None:
        try:
            call(path, "ping", timeout=timeout)
        except DaemonUnavailable:
            code = proc.poll()
            if code is not None:
                raise DaemonUnavailable(f"the daemon process died with returncode {code}") from None
            raise
    return True


def _daemon_pid(path: Path) -> int | None:
    """The pid the spawner recorded, if that process is still a daemon of this socket."""
    try:
        pid = int(path.with_name(path.name + ".pid").read_text())
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except (OSError, ValueError):
        return None
    return pid if SERVER_MODULE.encode() in cmdline and str(path).encode() in cmdline else None


def shutdown(timeout: float = STOP_TIMEOUT) -> bool:
    """Stop the daemon: True if it was running and has stopped, False if none was running.
    RuntimeError (ros2cli's words) if it is still there after ``timeout`` s."""
    path = socket_path()
    if not listening(path):
        return False
    deadline = time.monotonic() + timeout
    with contextlib.suppress(DaemonUnavailable, RuntimeError):
        call(path, "shutdown", timeout=timeout / 2)
    while listening(path):
        if time.monotonic() >= deadline - timeout / 4 and (pid := _daemon_pid(path)) is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGTERM)  # a daemon that does not answer
        if time.monotonic() >= deadline:
            raise RuntimeError("Timed out waiting for daemon to shutdown")
        time.sleep(0.05)
    return True
