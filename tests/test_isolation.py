"""Test isolation on DDS: every pytest process, and each pytest-xdist worker of ``make test``,
talks on a ROS_DOMAIN_ID of its own."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _conftest():
    """A fresh copy of the root conftest (importing it sets this process's ROS variables again:
    they are put back as they were)."""
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    spec = importlib.util.spec_from_file_location("avgen_root_conftest", ROOT / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for k, v in saved.items():
        if v is not None:
            os.environ[k] = v
    return module


@pytest.mark.parametrize("workers", [1, 2, 3, 16, 100])
@pytest.mark.parametrize("run", ["a1b2c3", "ffff0000", "0"])
def test_the_workers_of_a_run_have_distinct_portable_domain_ids(monkeypatch, workers: int, run: str):
    conftest = _conftest()
    monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", str(workers))
    monkeypatch.setenv("PYTEST_XDIST_TESTRUNUID", run)
    ids = []
    for w in range(workers):
        monkeypatch.setenv("PYTEST_XDIST_WORKER", f"gw{w}")
        ids.append(conftest._domain_id())
    assert len(set(ids)) == workers
    assert all(1 <= i <= 101 for i in ids)


def test_too_many_workers_is_a_clear_error(monkeypatch):
    conftest = _conftest()
    monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", "101")
    monkeypatch.setenv("PYTEST_XDIST_WORKER", "gw0")
    with pytest.raises(pytest.UsageError, match="at most 100 pytest-xdist workers"):
        conftest._domain_id()


def test_this_process_uses_its_domain_id():
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker and "AVGEN_TEST_DOMAIN_FIXED" not in os.environ:
        assert os.environ["ROS_DOMAIN_ID"] == str(_conftest()._domain_id())
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("tools/dds/localhost.xml")
