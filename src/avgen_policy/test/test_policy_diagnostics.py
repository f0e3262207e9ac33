"""stop_diagnostics: the STOP behaviour of a sampled waypoint policy, seeded and self-consistent,
and clear errors for what it cannot diagnose."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config
from avgen_policy.diagnostics import stop_behaviour


def _config(stop_bias: float):
    return load_config(
        "av_wan", "cpu", {"env": {"num_scenes": 2, "max_steps": 60}, "model": {"hidden": 16, "stop_bias": stop_bias}}
    )


@pytest.mark.parametrize("stop_bias", [3.0, -12.0])
def test_stop_behaviour_is_seeded_and_consistent(stop_bias: float) -> None:
    cfg = _config(stop_bias)
    torch.manual_seed(0)
    policy = build_policy(cfg)
    a = stop_behaviour(policy, cfg, decisions=25, num_envs=2, seed=3)
    assert a == stop_behaviour(policy, cfg, decisions=25, num_envs=2, seed=3)
    assert a["decisions"] == 50 and 0 <= a["decisions_at_goal"] <= 50
    assert a["stops_at_goal"] <= a["decisions_at_goal"]
    if stop_bias == -12.0:  # a dead STOP: never sampled, the episodes run to max_steps
        assert a["p_stop_elsewhere"] < 1e-4 and a["stops_at_goal"] == a["stops_elsewhere"] == 0
        assert a["episodes_stopped"] in (None, 0.0)
    else:  # STOP favoured (about a third of the probability): it is taken, and ends episodes
        assert a["p_stop_elsewhere"] > 0.1 and a["stops_elsewhere"] > 0 and a["episodes"] > 0
        assert a["episodes_stopped"] > 0.0
    if a["episodes"]:
        assert 0.0 <= a["episodes_reaching_goal_node"] <= a["episodes_within_1m"] <= 1.0
        assert a["distance_closest_m"] <= a["distance_start_m"]


def test_stop_diagnostics_refuses_av_nav_and_bad_counts(tmp_path: Path) -> None:
    cfg = load_config("av_nav", "cpu")
    with pytest.raises(ValueError, match="needs a waypoint agent"):
        stop_behaviour(build_policy(cfg), cfg, decisions=1, num_envs=1)
    path = checkpoint.save(tmp_path / "nav.pt", checkpoint.model_payload(build_policy(cfg), cfg))

    def run(*args: str) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "avgen_policy.tools.stop_diagnostics", *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120)

    r = run("--checkpoint", str(path))
    assert r.returncode == 1 and "is an AV-NAV agent" in r.stderr and "Traceback" not in r.stderr
    r = run("--checkpoint", "av_wan", "--decisions", "0")
    assert r.returncode == 1 and "--decisions and --envs must be at least 1" in r.stderr
    r = run("--checkpoint", str(tmp_path / "missing.pt"))
    assert r.returncode == 1 and "Traceback" not in r.stderr
