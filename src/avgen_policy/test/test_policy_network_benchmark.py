"""The network benchmark times each variant on one real rollout and reports what a user compares."""

from __future__ import annotations

import pytest
import torch

from avgen_policy.tools import network_benchmark

TINY = {
    "env": {"num_scenes": 1},
    "ppo": {"num_envs": 4, "num_steps": 2, "minibatches": 2},
    "model": {"hidden": 32},
    "imitation": {"replay": 1},
}


def test_each_variant_is_timed_on_the_same_rollout():
    threads = torch.get_num_threads()
    out = network_benchmark.measure("av_wan", "cpu", ["baseline", "channels_last", "minibatches"], 1, 1, TINY)
    assert torch.get_num_threads() == threads  # the caller's setting is given back
    assert out["decisions_per_update"] == 8 and out["imitation"] and out["replay_passes"] == 1
    rows = out["variants"]
    # minibatches 1 and 4 divide the 4 envs; 2 is the preset's own (the baseline), 8 does not divide
    assert set(rows) == {"baseline", "channels_last", "minibatches_1", "minibatches_4"}
    for row in rows.values():
        assert row["update_ms_per_decision"] > 0 and row["act_ms_per_decision"] > 0
        expected = 1000 / (row["update_ms_per_decision"] + row["act_ms_per_decision"])
        assert row["network_decisions_per_second"] == pytest.approx(expected, rel=0.01)
    assert rows["baseline"]["speedup_vs_baseline"] == 1.0


def test_bad_arguments_fail_in_one_line_before_any_simulation(capsys):
    assert network_benchmark.main(["--repeats", "0"]) == 1
    assert capsys.readouterr().err.strip() == "network_benchmark: error: --repeats and --warmup must be at least 1"
    assert network_benchmark.main(["--configs", "no_such_agent"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("network_benchmark: error:") and "no_such_agent" in err and len(err.splitlines()) == 1
