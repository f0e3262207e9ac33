"""Test-session set-up shared by every package's tests.

- Isolation: this pytest process (each pytest-xdist worker: ``make test`` runs two) and every
  ROS process it starts use a ROS_DOMAIN_ID of their own and discovery limited to localhost, so
  concurrent runs and workers never see each other's topics.
- The header names the machine (CPU, cores, NumPy / torch and their BLAS), so that a failure on
  a new machine is read against it.
- Slow tests (training, long benchmarks) are marked ``slow`` and skipped unless ``--run-slow``
  (``make test-slow``) asks for them; the long fault-injection runs (SIGKILLed training runs and
  nodes) are marked ``faults`` and skipped unless ``--run-faults`` (``make test-faults``). Their
  quick variants are unmarked and run in ``make test``.
"""

from __future__ import annotations

import os
import zlib
from pathlib import Path

import pytest


def _domain_id() -> int:
    """Fast DDS on Linux accepts 0..232; stay in 1..101 (the portable range), avoid 0 (default).
    The workers of one ``pytest -n N`` run share a run id: they take N consecutive ids, so two
    workers of a run never meet; a plain run derives its id from the pid."""
    worker, count = os.environ.get("PYTEST_XDIST_WORKER"), os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if worker and count:
        n = int(count)
        if n > 100:
            raise pytest.UsageError(f"at most 100 pytest-xdist workers have a ROS_DOMAIN_ID each, not {n}")
        slot = zlib.crc32(os.environ.get("PYTEST_XDIST_TESTRUNUID", str(os.getppid())).encode()) % (100 // n)
        return 1 + slot * n + int(worker.removeprefix("gw"))
    return 1 + os.getpid() % 101


def _isolate_ros() -> None:
    if "AVGEN_TEST_DOMAIN_FIXED" not in os.environ:
        os.environ["ROS_DOMAIN_ID"] = str(_domain_id())
    # the workspace's own default (tools/env.sh), whatever the shell had: on this machine only
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(Path(__file__).resolve().parent / "tools/dds/localhost.xml")
    os.environ.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")


_isolate_ros()


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run tests marked slow")
    parser.addoption("--run-faults", action="store_true", help="also run tests marked faults (fault injection)")


# The longest files of ``make test`` (the smoke training is about a third of the whole): they start
# first, so that the two workers finish together instead of one running them at the end alone.
LONGEST_FIRST = (  # by their call durations in a clean-clone `make test` (its --durations list)
    "test_policy_smoke.py",
    "test_policy_cli.py",
    "test_stack.py",
    "test_policy_smoke_frozen.py",
    "test_policy_training_faults.py",
    "test_policy_torchrun.py",
    "test_fuzz_messages.py",
    "test_replay.py",
    "test_ros2_bag.py",
    "test_sim_episodes.py",
    "test_sim_tools.py",
    "test_policy_kernels.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order
    for marker, option, target in (("slow", "--run-slow", "test-slow"), ("faults", "--run-faults", "test-faults")):
        if config.getoption(option):
            continue
        skip = pytest.mark.skip(reason=f"{marker}: run with {option} (make {target})")
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)


def pytest_report_header(config: pytest.Config) -> list[str]:
    """The machine first: a failure on a new CPU (another BLAS / oneDNN path, another speed) is
    read against it."""
    from avgen_sim import machine

    workers = getattr(config.option, "numprocesses", None)
    return [
        f"machine: {machine.summary()}",
        f"ROS_DOMAIN_ID: one per worker ({workers} workers, consecutive ids), localhost discovery"
        if workers
        else f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} (isolated, localhost discovery)",
    ]


def pytest_terminal_summary(terminalreporter) -> None:
    """The fault-injection tests' summary lines (``record_property("fault summary", line)``, which
    pytest-xdist carries back from its workers), one per fault class, at the very end."""
    lines = [
        value
        for reports in terminalreporter.stats.values()
        for report in reports
        for key, value in getattr(report, "user_properties", ())
        if key == "fault summary"
    ]
    if lines:
        terminalreporter.section("fault injection")
        for line in dict.fromkeys(lines):
            terminalreporter.write_line(line)
