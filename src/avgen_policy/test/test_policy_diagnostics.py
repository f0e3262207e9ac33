"""stop_diagnostics: the STOP behaviour of a sampled policy (waypoint agents and AV-NAV), seeded
and self-consistent, and clear errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config
from avgen_policy.diagnostics import stop_behaviour


def _config(agent: str, stop_bias: float):
    return load_config(
        agent, "cpu", {"env": {"num_scenes": 2, "max_steps": 60}, "model": {"hidden": 16, "stop_bias": stop_bias}}
    )


@pytest.mark.parametrize(("agent", "stop_bias"), [(a, b) for a in ("av_wan", "av_nav") for b in (3.0, -12.0)])
def test_stop_behaviour_is_seeded_and_consistent(agent: str, stop_bias: float) -> None:
    cfg = _config(agent, stop_bias)
    torch.manual_seed(0)
    policy = build_policy(cfg)
    a = stop_behaviour(policy, cfg, decisions=25, num_envs=2, seed=3)
    assert a == stop_behaviour(policy, cfg, decisions=25, num_envs=2, seed=3)
    assert a["decisions"] == 50 and 0 <= a["decisions_at_goal"] <= 50
    assert a["stops_at_goal"] <= a["decisions_at_goal"]
    if stop_bias == -12.0:  # a dead STOP: never sampled, the episodes run to max_steps
        assert a["p_stop_elsewhere"] < 1e-4 and a["stops_at_goal"] == a["stops_elsewhere"] == 0
        assert a["episodes_stopped"] in (None, 0.0)
    else:  # STOP favoured (a third of the waypoint probability, most of AV-NAV's): taken, ends episodes
        assert a["p_stop_elsewhere"] > 0.1 and a["stops_elsewhere"] > 0 and a["episodes"] > 0
        assert a["episodes_stopped"] > 0.0
    if a["episodes"]:
        assert 0.0 <= a["episodes_reaching_goal_node"] <= a["episodes_within_1m"] <= 1.0
        assert a["distance_closest_m"] <= a["distance_start_m"]


def test_stop_diagnostics_cli_av_nav_and_bad_counts(tmp_path: Path) -> None:
    cfg = _config("av_nav", -12.0)
    torch.manual_seed(0)
    path = checkpoint.save(tmp_path / "nav.pt", checkpoint.model_payload(build_policy(cfg), cfg))

    def run(*args: str) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "avgen_policy.tools.stop_diagnostics", *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120)

    r = run("--checkpoint", str(path), "--decisions", "10", "--envs", "2")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["decisions"] == 20 and out["stops_elsewhere"] == 0 and out["p_stop_elsewhere"] < 1e-4
    r = run("--checkpoint", "av_wan", "--decisions", "0")
    assert r.returncode == 1 and "--decisions and --envs must be at least 1" in r.stderr
    r = run("--checkpoint", str(tmp_path / "missing.pt"))
    assert r.returncode == 1 and "Traceback" not in r.stderr
