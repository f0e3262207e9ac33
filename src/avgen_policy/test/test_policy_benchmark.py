"""The training benchmark end to end (slow: it generates the 59 training scenes per process)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


@pytest.mark.slow
@pytest.mark.parametrize("nproc", [1, 2])
def test_benchmark_prints_the_decisions_of_every_process(nproc: int) -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "avgen_policy.tools.benchmark",
            "--configs",
            "av_wan",
            "--warmup",
            "1",
            "--updates",
            "1",
            "--nproc",
            str(nproc),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    row = out["av_wan"]
    assert row["nproc"] == nproc and row["timed_updates"] == 1 and row["envs"] == 8
    assert row["decisions_per_second"] > 0
    # process 0's time per decision, split into stages that add up to it (rounding aside)
    parts = row["breakdown_ms_per_decision"]
    assert {"acoustic_intensity", "depth", "occupancy", "planner", "ppo_update", "policy_act", "other"} <= set(parts)
    assert sum(parts.values()) == pytest.approx(row["process_ms_per_decision"], abs=0.02)
    assert 1.0 <= row["low_level_steps_per_decision"] <= 10.0
    assert row["weights"] == "random (a fresh network)"
    # process 0's progress bars, one per phase, on stderr (the JSON alone is on stdout)
    assert "benchmark av_wan: warm-up" in r.stderr and "benchmark av_wan: timed" in r.stderr


@pytest.mark.slow
def test_benchmark_without_breakdown_from_the_shipped_weights() -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "avgen_policy.tools.benchmark",
            "--configs",
            "av_gen",
            "--warmup",
            "0",
            "--updates",
            "1",
            "--nproc",
            "1",
            "--no-breakdown",
            "--weights",
            "shipped",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout)["av_gen"]
    assert row["decisions_per_second"] > 0 and row["weights"].endswith("models/av_gen.pt")
    assert not {"breakdown_ms_per_decision", "process_ms_per_decision", "low_level_steps_per_decision"} & set(row)
    assert "benchmark av_gen: timed" in r.stderr and "warm-up" not in r.stderr  # no bar for 0 warm-up updates
