"""The executor the nodes spin: its choice, and what a node relies on from it (messages in order
and none lost, services, timers, a clean stop at shutdown, callbacks' errors not swallowed)."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from avgen_ros import executor as ex


def test_the_events_executor_is_the_default_and_the_switch_picks_the_other(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ex.ENV, raising=False)
    assert ex.executor_name() == "events"
    monkeypatch.setenv(ex.ENV, " Single ")
    assert ex.executor_name() == "single"
    monkeypatch.setenv(ex.ENV, "multi")
    with pytest.raises(ex.ExecutorChoiceError, match=r"AVGEN_EXECUTOR='multi': expected one of events, single \(unset"):
        ex.make_executor()


@pytest.mark.parametrize("kind", ex.EXECUTORS)
def test_spin_delivers_every_message_in_order_serves_calls_runs_timers_and_stops_at_shutdown(
    kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(ex.ENV, kind)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("executor_test", context=context)
        peer = rclpy.create_node("executor_test_peer", context=context)
        executor = ex.make_executor(context=context)
        assert isinstance(executor, SingleThreadedExecutor) == (kind == "single")
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        got: list[int] = []
        node.create_subscription(Header, "/executor_test", lambda m: got.append(int(m.frame_id)), reliable)
        node.create_service(Trigger, "/executor_test/trigger", lambda req, resp: setattr(resp, "success", True) or resp)
        ticks = [0]
        node.create_timer(0.02, lambda: ticks.__setitem__(0, ticks[0] + 1))
        pub = peer.create_publisher(Header, "/executor_test", reliable)
        client = peer.create_client(Trigger, "/executor_test/trigger")
        answers: list[bool] = []

        def drive() -> None:  # another thread, as a graph client or the middleware would be
            deadline = time.monotonic() + 20.0
            while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.01)
            for i in range(100):
                pub.publish(Header(frame_id=str(i)))
            while len(got) < 100 and time.monotonic() < deadline:
                time.sleep(0.01)
            client.wait_for_service(timeout_sec=10.0)
            future = client.call_async(Trigger.Request())
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            answers.append(future.done() and future.result().success)
            while ticks[0] < 3 and time.monotonic() < deadline:
                time.sleep(0.01)
            context.shutdown()

        executor.add_node(peer)  # the client's response comes through the same executor
        worker = threading.Thread(target=drive, daemon=True)
        worker.start()
        stopped: list[type] = []

        def spin() -> None:
            try:
                ex.spin(node, executor)
            except ExternalShutdownException as exc:  # as rclpy.spin raises it; node.run catches it
                stopped.append(type(exc))

        spinner = threading.Thread(target=spin, daemon=True)
        spinner.start()
        spinner.join(timeout=30.0)
        assert not spinner.is_alive(), "spin did not return after the context shut down"
        assert stopped == [ExternalShutdownException]
        worker.join(timeout=5.0)
        assert got == list(range(100))
        assert answers == [True]
        assert ticks[0] >= 3
    finally:
        context.try_shutdown()


@pytest.mark.parametrize("kind", ex.EXECUTORS)
def test_an_error_in_a_callback_reaches_the_caller_of_spin(kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ex.ENV, kind)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("executor_error_test", context=context)

        def fail() -> None:
            raise RuntimeError("a callback failed")

        node.create_timer(0.01, fail)
        with pytest.raises(RuntimeError, match="a callback failed"):
            ex.spin(node, ex.make_executor(context=context))
    finally:
        context.try_shutdown()
