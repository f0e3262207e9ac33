"""Who can talk to the graph: with the workspace's default settings a participant is not reached
from another host, here another network namespace joined to this one's by a veth pair.

The positive control opens discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``) across the same
link, so the negative result cannot come from a broken link or a slow start. Where network
namespaces cannot be made (not root, no ``ip``), the test checks that the setting is applied.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "tools" / "run"
TOPIC = "/avgen_discovery_probe"
TALKER = f"""
import time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("discovery_talker")
pub = node.create_publisher(String, "{TOPIC}", 10)
end = time.monotonic() + float(__import__("sys").argv[1])
while time.monotonic() < end:
    pub.publish(String(data="hello"))
    rclpy.spin_once(node, timeout_sec=0.1)
"""
LISTENER = f"""
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("discovery_listener")
got = []
node.create_subscription(String, "{TOPIC}", lambda m: got.append(m.data), 10)
end = time.monotonic() + float(sys.argv[1])
while not got and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
print("received" if got else "nothing", flush=True)
"""


def _default_env(**extra: str) -> dict[str, str]:
    """This process's environment with the user's discovery settings removed, so that
    ``tools/run`` applies the workspace's defaults."""
    user = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY", "FASTRTPS_DEFAULT_PROFILES_FILE")
    env = {k: v for k, v in os.environ.items() if k not in user}
    env.pop("AVGEN_ENV_SOURCED", None)
    env.update(extra)
    return env


def test_the_workspace_environment_keeps_discovery_on_this_machine():
    """Fast DDS gets tools/dds/localhost.xml (UDP on 127.0.0.1; LOCALHOST's shared memory leaves
    restarted nodes deaf, docs/dds.md); the user's own settings are kept."""
    show = (
        'import os; print(os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"), '
        'os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"))'
    )

    def shown(env: dict[str, str]) -> list[str]:
        result = subprocess.run([str(RUN), "python", "-c", show], env=env, capture_output=True, text=True)
        return result.stdout.split() or [result.stderr]

    profile = str(ROOT / "tools" / "dds" / "localhost.xml")
    assert shown(_default_env()) == ["SYSTEM_DEFAULT", profile]
    assert Path(profile).is_file()
    assert shown(_default_env(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")) == ["SUBNET", "None"]  # the user's choice
    assert shown(_default_env(ROS_LOCALHOST_ONLY="0")) == ["None", "None"]  # set either way is a choice too
    mine = _default_env(FASTRTPS_DEFAULT_PROFILES_FILE="/etc/my_profile.xml")
    assert shown(mine) == ["LOCALHOST", "/etc/my_profile.xml"]  # a profile of the user's own: the rmw's LOCALHOST
    other = _default_env(RMW_IMPLEMENTATION="rmw_cyclonedds_cpp")
    assert shown(other) == ["LOCALHOST", "None"]


def test_doctor_warns_when_the_graph_is_open_to_the_subnet():
    from avgen_bringup import doctor

    saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    saved_profile = os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"]  # conftest's: the workspace profile
    try:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        opened = doctor.check_discovery()
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        closed = doctor.check_discovery()
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
        by_profile = doctor.check_discovery()
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(Path(__file__).parent / "someone_elses.xml")
        unknown = doctor.check_discovery()
    finally:
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = saved_profile
        if saved is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved
    assert opened.ok and opened.warn
    assert "without DDS security" in opened.detail and "/avgen/action" in opened.detail
    assert "LOCALHOST" in opened.hint
    assert closed.ok and not closed.warn
    assert by_profile.ok and not by_profile.warn and "127.0.0.1" in by_profile.detail
    assert unknown.ok and unknown.warn  # another profile under SYSTEM_DEFAULT: nobody knows what it opens


class Namespaces:
    """Two network namespaces joined by a veth pair (10.231.x.1 and .2, multicast routed on it)."""

    def __init__(self) -> None:
        tag = uuid.uuid4().hex[:6]
        self.names = (f"avgen_a_{tag}", f"avgen_b_{tag}")
        self.links = (f"va{tag}", f"vb{tag}")
        subnet = 200 + int(tag[:2], 16) % 50
        self.addresses = (f"10.231.{subnet}.1/24", f"10.231.{subnet}.2/24")

    def __enter__(self) -> Namespaces:
        a, b = self.names
        va, vb = self.links
        self.ip("netns", "add", a)
        try:
            self.ip("netns", "add", b)
            self.ip("link", "add", va, "netns", a, "type", "veth", "peer", "name", vb, "netns", b)
            for ns, link, address in zip(self.names, self.links, self.addresses, strict=True):
                self.ip("-n", ns, "link", "set", "lo", "up")
                self.ip("-n", ns, "addr", "add", address, "dev", link)
                self.ip("-n", ns, "link", "set", link, "up", "multicast", "on")
                self.ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", link)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        for ns in self.names:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)

    @staticmethod
    def ip(*args: str) -> None:
        result = subprocess.run(["ip", *args], capture_output=True, text=True)
        if result.returncode != 0:
            raise OSError(f"ip {' '.join(args)}: {result.stderr.strip()}")

    def exchange(self, env: dict[str, str], listen_s: float) -> str:
        """A talker in the first namespace, a listener in the second: what the listener got."""
        a, b = self.names
        talker = subprocess.Popen(
            ["ip", "netns", "exec", a, str(RUN), "python", "-c", TALKER, str(listen_s + 15)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            listener = subprocess.run(
                ["ip", "netns", "exec", b, str(RUN), "python", "-c", LISTENER, str(listen_s)],
                env=env,
                capture_output=True,
                text=True,
                timeout=listen_s + 60,
            )
        finally:
            talker.kill()
            talker.wait()
        return listener.stdout.strip().splitlines()[-1] if listener.stdout.strip() else listener.stderr


def _namespaces_available() -> str | None:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return "network namespaces need root and iproute2's ip"
    probe = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    return None if probe.returncode == 0 else f"ip netns: {probe.stderr.strip()}"


def test_a_default_participant_is_not_reached_from_another_network_namespace():
    why = _namespaces_available()
    if why:
        pytest.skip(why)  # test_the_workspace_environment_keeps_discovery_on_this_machine covers the setting
    domain = os.environ["ROS_DOMAIN_ID"]
    with Namespaces() as ns:
        start = time.monotonic()
        opened = ns.exchange(_default_env(ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET"), 30.0)
        assert opened == "received", f"the positive control (SUBNET across the veth link) failed: {opened}"
        # The listener waits at least as long as the open exchange took, start-up included, and
        # never less than 8 s.
        window = max(8.0, time.monotonic() - start)
        default = ns.exchange(_default_env(ROS_DOMAIN_ID=domain), window)
        assert default == "nothing", f"a participant with the default settings was reached: {default}"


def test_doctor_warns_when_the_kernel_caps_the_profiles_udp_buffers(tmp_path: Path):
    """With the workspace profile everything goes over UDP; 208 KB buffers slow the loop down."""
    from avgen_bringup import doctor

    (tmp_path / "rmem_max").write_text("212992\n")
    (tmp_path / "wmem_max").write_text("4194304\n")
    capped = doctor.check_udp_buffers(tmp_path)
    assert capped.ok and capped.warn
    assert "net.core.rmem_max=212992" in capped.detail and "wmem_max" not in capped.detail
    assert "sysctl -w net.core.rmem_max=4194304" in capped.hint
    (tmp_path / "rmem_max").write_text("8388608\n")
    assert not doctor.check_udp_buffers(tmp_path).warn
    (tmp_path / "rmem_max").write_text("garbage")
    unreadable = doctor.check_udp_buffers(tmp_path)
    assert unreadable.ok and unreadable.warn and "cannot read" in unreadable.detail
