"""What rclpy costs per delivered message, on its SingleThreadedExecutor and on its EventsExecutor
(the figures of docs/performance.md, "The closed loop"). Prints JSON.

  tools/run python tools/probes/rclpy_overhead.py [--messages 500]

A publisher process sends small messages at 200 Hz to a subscriber in this process, which spins
an executor with ``spin_once`` and reports its CPU time (all threads) per message: alone, with 8
more publishers and 8 more subscriptions (a node of the loop has about that many), and with those
entities made without rclpy's default QoS event handlers; on the SingleThreadedExecutor and on
the EventsExecutor (what ``avgen_ros.executor`` spins). Then the EventsExecutor's ``spin()``, and
its ``spin_once()`` without a timeout, serve one subscriber in a process of their own while the
same messages are sent: each reports how many it took, and the share of a core it used once they
had all been sent (the process is killed then: in these wheels neither takes anything or
returns; with a timeout ``spin_once`` works).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import random
import time


def _publish(domain: int, count: int, rate: float) -> None:
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Header

    rclpy.init()
    node = Node("overhead_probe_pub")
    pub = node.create_publisher(Header, "/overhead_probe", 10)
    deadline = time.monotonic() + 10.0
    while node.count_subscribers("/overhead_probe") == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)  # the subscriber's executor is spinning by now
    for _ in range(count):
        pub.publish(Header(frame_id="x"))
        time.sleep(1.0 / rate)
    node.destroy_node()
    rclpy.try_shutdown()


def _subscriber(extra: int, handlers: bool, count: int, events: bool = False) -> dict:
    import rclpy
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from std_msgs.msg import Header, String

    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("overhead_probe_sub", context=context)
    sub_kw = {} if handlers else {"event_callbacks": SubscriptionEventCallbacks(use_default_callbacks=False)}
    pub_kw = {} if handlers else {"event_callbacks": PublisherEventCallbacks(use_default_callbacks=False)}
    got = [0]
    node.create_subscription(Header, "/overhead_probe", lambda m: got.__setitem__(0, got[0] + 1), 10, **sub_kw)
    for i in range(extra):
        node.create_subscription(String, f"/overhead_probe_idle_{i}", lambda m: None, 10, **sub_kw)
        node.create_publisher(String, f"/overhead_probe_out_{i}", 10, **pub_kw)
    publisher = mp.get_context("spawn").Process(
        target=_publish, args=(int(os.environ["ROS_DOMAIN_ID"]), count + 100, 200.0)
    )
    publisher.start()
    try:
        ex = (EventsExecutor if events else SingleThreadedExecutor)(context=context)
        ex.add_node(node)
        deadline = time.monotonic() + 60.0
        while got[0] < 100 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.5)
        cpu0, n0 = time.process_time(), got[0]
        while got[0] < n0 + count and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.5)
        n = got[0] - n0
        return {"messages": n, "cpu_ms_per_message": round(1000.0 * (time.process_time() - cpu0) / max(n, 1), 3)}
    finally:
        publisher.join(timeout=30)
        if publisher.is_alive():
            publisher.kill()
        context.try_shutdown()


def _events_spin(domain: int, taken, how: str) -> None:
    """A subscriber spun by rclpy's EventsExecutor without a deadline (``how``: ``spin`` or
    ``spin_once``, no timeout), counting into ``taken`` (the parent kills it: in these wheels
    neither returns)."""
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from std_msgs.msg import Header

    rclpy.init()
    node = Node("overhead_probe_events")

    def on_message(_msg) -> None:
        with taken.get_lock():
            taken.value += 1

    node.create_subscription(Header, "/overhead_probe", on_message, 10)
    ex = EventsExecutor()
    ex.add_node(node)
    while True:
        ex.spin() if how == "spin" else ex.spin_once()


def _events_case(count: int, how: str) -> dict:
    from avgen_bringup.memory import cpu_seconds

    spawn = mp.get_context("spawn")
    domain = int(os.environ["ROS_DOMAIN_ID"])
    taken = spawn.Value("i", 0)
    child = spawn.Process(target=_events_spin, args=(domain, taken, how), daemon=True)
    child.start()
    publisher = spawn.Process(target=_publish, args=(domain, count, 200.0), daemon=True)
    publisher.start()
    try:
        publisher.join(timeout=60)
        time.sleep(1.0)  # the last messages' way through the middleware
        cpu0, t0 = cpu_seconds(child.pid) or 0.0, time.monotonic()
        time.sleep(2.0)
        share = ((cpu_seconds(child.pid) or 0.0) - cpu0) / (time.monotonic() - t0)
        return {"messages_sent": count, "messages_taken": taken.value, "cpu_share_of_a_core_after": round(share, 2)}
    finally:
        for proc in (child, publisher):
            if proc.is_alive():
                proc.kill()
            proc.join(timeout=5)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--messages", type=int, default=500, help="timed messages per case (default 500)")
    args = p.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(120, 200)))
    from avgen_sim import machine

    out = {
        "probe": "rclpy_overhead",
        "machine": machine.describe(),
        "single_threaded": {
            "one_subscription": _subscriber(0, True, args.messages),
            "plus_8_publishers_8_subscriptions": _subscriber(8, True, args.messages),
            "plus_8_and_8_without_qos_event_handlers": _subscriber(8, False, args.messages),
        },
        "events_executor_spin_once": {
            "one_subscription": _subscriber(0, True, args.messages, events=True),
            "plus_8_publishers_8_subscriptions": _subscriber(8, True, args.messages, events=True),
            "plus_8_and_8_without_qos_event_handlers": _subscriber(8, False, args.messages, events=True),
        },
        "events_executor_spin_one_subscription": _events_case(args.messages, "spin"),
        "events_executor_spin_once_without_timeout_one_subscription": _events_case(args.messages, "spin_once"),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
