"""The executor every AV-GeN node and graph client spins, chosen in one place.

rclpy's SingleThreadedExecutor rebuilds its wait set from every entity of its nodes (services,
timers, subscriptions, QoS event handlers) in Python at each wake-up, and a node of the loop wakes
several times per low-level step. rclpy's EventsExecutor (``rclpy.experimental``, C++) queues
each entity's events as the middleware reports them and costs less than half as much per
delivered message (``tools/probes/rclpy_overhead.py``; docs/performance.md, "The closed loop").

In these wheels (rclpy 7.1 of Jazzy) it fails only when asked to wait without a deadline: ``spin()``
and ``spin_once()`` with no timeout take no message and never return, not even after
``rclpy.shutdown()``. With a finite timeout it works (messages, timers, services, clients,
lifecycle transitions, exceptions raised by callbacks). So :func:`spin` runs ``spin_once`` with a
timeout until the context shuts down. It also ignores callback groups: no AV-GeN node uses them.

``AVGEN_EXECUTOR=single`` (the environment of the node or client) selects rclpy's
SingleThreadedExecutor instead, e.g. to compare the two or to rule the executor out.
"""

from __future__ import annotations

import os

from rclpy.executors import SingleThreadedExecutor

from avgen_common.errors import AvgenError

EXECUTORS = ("events", "single")
ENV = "AVGEN_EXECUTOR"
SPIN_TICK = 0.25  # seconds one spin_once may wait: how soon a shutdown is seen without a wake-up


class ExecutorChoiceError(AvgenError, ValueError):
    """``AVGEN_EXECUTOR`` names no executor (tools and nodes print it as one line)."""


def executor_name() -> str:
    """``events`` (default) or ``single``, from ``AVGEN_EXECUTOR``; a clear error for anything else."""
    name = os.environ.get(ENV, "").strip().lower() or "events"
    if name not in EXECUTORS:
        raise ExecutorChoiceError(f"{ENV}={os.environ[ENV]!r}: expected one of {', '.join(EXECUTORS)} (unset: events)")
    return name


def make_executor(context=None):
    """A fresh executor of the selected kind for ``context`` (the default context if None)."""
    if executor_name() == "single":
        return SingleThreadedExecutor(context=context)
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


def spin(node, executor=None) -> None:
    """Spin ``node`` until its context shuts down (Ctrl-C, ``rclpy.shutdown()``). As with
    ``rclpy.spin``, callbacks' exceptions propagate, and a shutdown while waiting raises
    ``ExternalShutdownException`` (``avgen_ros.node.run`` takes it as a clean stop)."""
    executor = executor if executor is not None else make_executor(node.context)
    executor.add_node(node)
    while node.context.ok():
        executor.spin_once(timeout_sec=SPIN_TICK)
