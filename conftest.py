"""Test-session set-up shared by every package's tests.

- Isolation: this pytest process and every ROS process it starts use a ROS_DOMAIN_ID of their
  own (derived from the pid) and discovery limited to localhost, so concurrent runs never see
  each other's topics.
- The header names the machine (CPU, cores, NumPy / torch and their BLAS), so that a failure on
  a new machine is read against it.
- Slow tests (training, long benchmarks) are marked ``slow`` and skipped unless ``--run-slow``
  (``make test-slow``) asks for them.
"""

from __future__ import annotations

import os

import pytest


def _isolate_ros() -> None:
    if "AVGEN_TEST_DOMAIN_FIXED" not in os.environ:
        # Fast DDS on Linux accepts 0..232; stay in 1..101 (the portable range), avoid 0 (default).
        os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 101)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")


_isolate_ros()


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run tests marked slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow (make test-slow)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


def pytest_report_header(config: pytest.Config) -> list[str]:
    """The machine first: a failure on a new CPU (another BLAS / oneDNN path, another speed) is
    read against it."""
    from avgen_sim import machine

    return [
        f"machine: {machine.summary()}",
        f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} (isolated, localhost discovery)",
    ]
