"""Does a subscriber restarted after a SIGKILL still receive large best-effort messages?

  tools/run python tools/dds/restart_probe.py --mode localhost --restarts 30
  tools/run python tools/dds/restart_probe.py --mode profile --restarts 30

One publisher sends a 128 KB sensor_msgs/Image (the size of one step of BinauralAudio) and a
small std_msgs/Int32 every 10 ms, both with sensor-data QoS. A subscriber process is started,
counts both for ``--listen`` seconds, and is SIGKILLed; then the next one starts, as the stack's
supervisor restarts a killed node. A restart is *deaf* when it received small messages but
fewer than half as many large ones. Prints JSON: the mode, restarts, deaf restarts and each one's
counts. ``--mode``: ``localhost`` (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, which makes
rmw_fastrtps add its shared-memory transport), ``profile`` (the workspace default,
tools/dds/localhost.xml: UDP on 127.0.0.1), ``subnet``. Results: docs/dds.md.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

PROFILE = Path(__file__).resolve().parent / "localhost.xml"
BIG = 128_000  # bytes: 2 x 16000 float32, one step of audio


def _publisher() -> None:
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from std_msgs.msg import Int32

    rclpy.init()
    node = rclpy.create_node("restart_probe_pub")
    big = node.create_publisher(Image, "/restart_probe/big", qos_profile_sensor_data)
    small = node.create_publisher(Int32, "/restart_probe/small", qos_profile_sensor_data)
    image = Image(height=1, width=BIG, step=BIG, encoding="mono8", data=bytes(BIG))
    count = [0]

    def tick() -> None:
        count[0] += 1
        big.publish(image)
        small.publish(Int32(data=count[0]))

    node.create_timer(0.01, tick)
    rclpy.spin(node)


def _subscriber() -> None:
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from std_msgs.msg import Int32

    rclpy.init()
    node = rclpy.create_node("restart_probe_sub")
    got = {"big": 0, "small": 0}

    def counter(name: str):
        return lambda _msg: got.__setitem__(name, got[name] + 1)

    node.create_subscription(Image, "/restart_probe/big", counter("big"), qos_profile_sensor_data)
    node.create_subscription(Int32, "/restart_probe/small", counter("small"), qos_profile_sensor_data)
    node.create_timer(0.25, lambda: print(json.dumps(got), flush=True))
    rclpy.spin(node)


def environment(mode: str, domain: int) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_LOCALHOST_ONLY")}
    env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    env["ROS_DOMAIN_ID"] = str(domain)
    if mode == "profile":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    else:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = mode.upper()
    return env


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 2)[2])
    parser.add_argument("--mode", choices=("localhost", "profile", "subnet"), default="profile")
    parser.add_argument("--restarts", type=int, default=30, help="subscriber processes started and killed")
    parser.add_argument("--listen", type=float, default=3.0, help="seconds each subscriber runs before its SIGKILL")
    parser.add_argument("--domain", type=int, default=90, help="ROS_DOMAIN_ID of the probe (keep it apart)")
    parser.add_argument("--role", choices=("pub", "sub"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "pub":
        _publisher()
        return 0
    if args.role == "sub":
        _subscriber()
        return 0
    if args.restarts < 1 or args.listen <= 0:
        parser.error("--restarts must be at least 1 and --listen positive")
    env = environment(args.mode, args.domain)
    me = [sys.executable, str(Path(__file__).resolve())]
    pub = subprocess.Popen([*me, "--role", "pub"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows = []
    try:
        for _ in range(args.restarts):
            sub = subprocess.Popen([*me, "--role", "sub"], env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
            time.sleep(args.listen)
            sub.send_signal(signal.SIGKILL)
            out, _ = sub.communicate()
            last = {"big": 0, "small": 0}
            for line in out.decode().splitlines():  # the SIGKILL may have cut the last one
                with contextlib.suppress(json.JSONDecodeError):
                    last = json.loads(line)
            rows.append({**last, "deaf": last["small"] > 0 and last["big"] < last["small"] / 2})
    finally:
        pub.send_signal(signal.SIGINT)
        try:
            pub.wait(10)
        except subprocess.TimeoutExpired:
            pub.kill()
    print(json.dumps({"mode": args.mode, "restarts": len(rows), "deaf": sum(r["deaf"] for r in rows), "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
