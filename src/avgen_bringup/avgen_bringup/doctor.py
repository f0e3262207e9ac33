"""``ros2 run avgen_bringup doctor``: check that this machine can run the AV-GeN stack.

Each check says what it looked at and, when it fails, what to do. Exit code 0 when all pass
(a WARN passes: it says what is exposed, such as a discovery range open to the subnet).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

# tools/env.sh's default Fast DDS profile (discovery and data on 127.0.0.1 only)
LOCALHOST_PROFILE = Path(os.environ.get("AVGEN_ROOT", Path(__file__).resolve().parents[3])) / "tools/dds/localhost.xml"
WORKSPACE_PACKAGES = ("avgen_msgs", "avgen_sim", "avgen_perception", "avgen_planner", "avgen_policy", "avgen_bringup")


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    hint: str = ""
    warn: bool = False  # passes, but the user should know (printed as WARN)


def check_python() -> Check:
    version = ".".join(str(v) for v in sys.version_info[:3])
    ok = sys.version_info[:2] == (3, 11)
    return Check("python", ok, f"{version} at {sys.executable}", "" if ok else "ROS 2 Jazzy wheels need Python 3.11")


def check_rclpy() -> Check:
    try:
        import rclpy
        from rclpy.impl.implementation_singleton import rclpy_implementation  # noqa: F401
    except Exception as exc:  # ImportError or a missing shared library
        return Check("rclpy", False, f"{type(exc).__name__}: {exc}", "run 'make setup', then 'source ./activate'")
    return Check("rclpy", True, f"imported from {os.path.dirname(rclpy.__file__)}")


def check_workspace() -> Check:
    from ament_index_python import get_packages_with_prefixes

    found = get_packages_with_prefixes()
    missing = [p for p in WORKSPACE_PACKAGES if p not in found]
    if missing:
        return Check(
            "workspace",
            False,
            f"not in the ament index: {', '.join(missing)}",
            "run 'make setup' (colcon build) and 'source ./activate'",
        )
    return Check("workspace", True, f"{len(WORKSPACE_PACKAGES)} packages under {os.path.dirname(found['avgen_msgs'])}")


def check_interfaces() -> Check:
    try:
        from rclpy.serialization import deserialize_message, serialize_message

        module = importlib.import_module("avgen_msgs.msg")
        msg = module.BinauralAudio(sample_rate=16000, channels=2, samples_per_channel=1, data=[0.25, -0.5])
        back = deserialize_message(serialize_message(msg), module.BinauralAudio)
        ok = list(back.data) == [0.25, -0.5]
    except Exception as exc:
        return Check("interfaces", False, f"{type(exc).__name__}: {exc}", "rebuild: 'make setup'")
    return Check("interfaces", ok, "avgen_msgs serializes" if ok else "round trip changed the data")


def check_dds(timeout_s: float = 10.0) -> Check:
    """Publish and receive one message in-process over the middleware on this domain."""
    import rclpy
    from std_msgs.msg import String

    from avgen_ros.executor import make_executor

    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    rmw = os.environ.get("RMW_IMPLEMENTATION", "default")
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("avgen_doctor", context=context)
        got: list[str] = []
        node.create_subscription(String, "/avgen_doctor/ping", lambda m: got.append(m.data), 10)
        pub = node.create_publisher(String, "/avgen_doctor/ping", 10)
        executor = make_executor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout_s
        while not got and time.monotonic() < deadline:
            if pub.get_subscription_count():
                pub.publish(String(data="ping"))
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
    finally:
        context.try_shutdown()
    if not got:
        return Check(
            "dds",
            False,
            f"no message within {timeout_s:.0f} s (domain {domain}, {rmw})",
            "check ROS_DOMAIN_ID / ROS_AUTOMATIC_DISCOVERY_RANGE and firewall settings",
        )
    return Check("dds", True, f"loopback message delivered (domain {domain}, {rmw})")


def check_discovery() -> Check:
    """Who can reach this machine's graph: these wheels' Fast DDS is built without DDS security,
    so an open discovery range lets any host on the network publish commands."""
    range_ = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").upper()
    localhost_only = os.environ.get("ROS_LOCALHOST_ONLY", "")
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    if range_ == "OFF":
        return Check("discovery", True, "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: no automatic discovery")
    if range_ == "LOCALHOST" or (not range_ and localhost_only == "1"):
        return Check("discovery", True, "limited to this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)")
    profile = os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "")
    if range_ == "SYSTEM_DEFAULT" and profile and Path(profile).resolve() == LOCALHOST_PROFILE.resolve():
        where = "Fast DDS over UDP on 127.0.0.1: tools/dds/localhost.xml"
        return Check("discovery", True, f"limited to this machine ({where})")
    setting = f"ROS_AUTOMATIC_DISCOVERY_RANGE={range_}" if range_ else "ROS_AUTOMATIC_DISCOVERY_RANGE unset"
    peers = os.environ.get("ROS_STATIC_PEERS", "")
    return Check(
        "discovery",
        True,
        f"open to the subnet without DDS security ({setting}{', ROS_STATIC_PEERS=' + peers if peers else ''}): "
        f"any host there on ROS_DOMAIN_ID {domain} can publish /avgen/action and call the reset service",
        "unless that is meant (a robot and a laptop), 'source ./activate' in a shell without discovery "
        "settings of its own, or export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (README: Who can talk to the graph)",
        warn=True,
    )


UDP_BUFFER = 4 * 1024 * 1024  # bytes: what tools/dds/localhost.xml asks for each socket


def check_udp_buffers(proc: Path = Path("/proc/sys/net/core")) -> Check:
    """The workspace profile sends everything over UDP: a step's audio (128 KB) and maps (200 KB)
    arrive in bursts, and with the kernel's usual 208 KB socket buffers the closed loop ran at 28
    instead of 45 steps/s (docs/dds.md).
    The kernel caps what a socket asks for at ``rmem_max`` / ``wmem_max``."""
    profile = os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "")
    if not profile or Path(profile).resolve() != LOCALHOST_PROFILE.resolve():
        return Check("udp buffers", True, "not this workspace's Fast DDS profile: not checked")
    try:
        limits = {name: int((proc / name).read_text()) for name in ("rmem_max", "wmem_max")}
    except (OSError, ValueError) as exc:
        return Check("udp buffers", True, f"cannot read the kernel's limits ({exc})", warn=True)
    low = {name: value for name, value in limits.items() if value < UDP_BUFFER}
    if low:
        return Check(
            "udp buffers",
            True,
            "socket buffers capped below the profile's 4 MB ("
            + ", ".join(f"net.core.{n}={v}" for n, v in low.items())
            + "): large messages may be lost in bursts and the loop slows down",
            f"sudo sysctl -w net.core.rmem_max={UDP_BUFFER} net.core.wmem_max={UDP_BUFFER} (docs/dds.md)",
            warn=True,
        )
    return Check("udp buffers", True, f"the kernel allows the profile's 4 MB socket buffers ({limits['rmem_max']})")


CHECKS: tuple[Callable[[], Check], ...] = (
    check_python,
    check_rclpy,
    check_workspace,
    check_interfaces,
    check_discovery,
    check_udp_buffers,
    check_dds,
)


def run_checks() -> list[Check]:
    results = []
    for check in CHECKS:
        result = check()
        results.append(result)
        if not result.ok and check in (check_rclpy, check_workspace):
            break  # later checks need these
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ros2 run avgen_bringup doctor", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    args = parser.parse_args(argv)
    results = run_checks()
    if args.json:
        print(json.dumps([asdict(r) for r in results], indent=2))
    else:
        for r in results:
            print(f"{('WARN' if r.warn else 'OK  ') if r.ok else 'FAIL'} {r.name:<11} {r.detail}")
            if r.hint:
                print(f"     {'':<11} -> {r.hint}")
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
