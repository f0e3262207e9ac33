"""Run-time config changes: the same checks as a config file, the same reasons."""

from __future__ import annotations

import pytest

from avgen_common.config import ConfigError, replace_fields
from avgen_sim.simloop import SimConfig


def test_replace_fields_applies_valid_changes():
    cfg = replace_fields(SimConfig(), {"max_steps": 20}, "sim")
    assert cfg.max_steps == 20 and cfg.grid_size == SimConfig().grid_size


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        ({"max_steps": 0}, "sim: max_steps must be at least 1, got 0"),
        ({"max_steps": 2.5}, "sim.max_steps: expected an integer, got 2.5"),
        ({"no_such": 1}, "unknown key 'sim.no_such'"),
    ],
)
def test_replace_fields_refuses_with_the_reason(changes, reason):
    with pytest.raises(ConfigError) as exc:
        replace_fields(SimConfig(), changes, "sim")
    assert str(exc.value) == reason
