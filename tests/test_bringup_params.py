"""The parameter files under avgen_bringup/config match the nodes' config dataclasses."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from avgen_common.config import ConfigError, from_dict
from avgen_perception.acoustic_map import AcousticMapConfig
from avgen_perception.occupancy import OccupancyConfig
from avgen_planner.decision import DecisionConfig
from avgen_planner.planner import PlannerConfig
from avgen_sim.depth import DepthCamera

CONFIG = Path(__file__).resolve().parents[1] / "src" / "avgen_bringup" / "config"
SECTIONS = {
    "occupancy_node": {"map": OccupancyConfig, "camera": DepthCamera},
    "acoustic_node": {"acoustic": AcousticMapConfig},
    "planner_node": {"planner": PlannerConfig, "decision": DecisionConfig},
}


@pytest.mark.parametrize("node", sorted(SECTIONS))
def test_parameter_file_sections_are_valid_configs(node: str):
    doc = yaml.safe_load((CONFIG / f"{node}.yaml").read_text())
    params = doc[node]["ros__parameters"]
    assert params["use_sim_time"] is True
    for section, cls in SECTIONS[node].items():
        assert from_dict(cls, params[section], section) == cls()  # the files state the defaults


def test_config_validation_names_the_wrong_key():
    with pytest.raises(ConfigError, match=r"unknown key 'map\.cel_size'"):
        from_dict(OccupancyConfig, {"cel_size": 0.1}, "map")
    with pytest.raises(ConfigError, match=r"map\.global_cells: expected an integer, got 'big'"):
        from_dict(OccupancyConfig, {"global_cells": "big"}, "map")
    with pytest.raises(ConfigError, match=r"planner: max_actions must be at least 1"):
        from_dict(PlannerConfig, {"max_actions": 0}, "planner")
