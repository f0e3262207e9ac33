"""avgen_ros.node.run: how a node process ends (no ROS graph needed: spin is replaced)."""

from __future__ import annotations

import pytest
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node

from avgen_ros import node as ros_node


def test_the_shutdown_race_of_a_ctrl_c_is_a_clean_stop(monkeypatch):
    """SIGINT's handler shuts the context down while the executor builds its wait set: rclpy raises
    RCLError. That is a clean stop (exit 0), not a traceback in the node's log."""

    def spin_into_the_race(node):
        rclpy.shutdown()  # what the deferred signal handler does
        raise RCLError("failed to initialize wait set: the given context is not valid")

    monkeypatch.setattr(ros_node, "spin", spin_into_the_race)
    assert ros_node.run(lambda: Node("race_probe"), ["race_probe"]) == 0


def test_an_rcl_error_while_running_is_not_swallowed(monkeypatch):
    def failing_spin(node):
        raise RCLError("failed to take a message")

    monkeypatch.setattr(ros_node, "spin", failing_spin)
    with pytest.raises(RCLError, match="failed to take a message"):
        ros_node.run(lambda: Node("error_probe"), ["error_probe"])
