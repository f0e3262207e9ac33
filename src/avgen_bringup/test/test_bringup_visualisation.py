"""The shipped RViz 2 config and Foxglove layout: they parse, and every topic they name is one the
stack publishes, with the QoS its publisher offers (taken from the nodes' own source)."""

from __future__ import annotations

import json
import re
import runpy
from pathlib import Path

import pytest
import setuptools
import yaml

PACKAGE = Path(__file__).resolve().parents[1]
SRC = PACKAGE.parent
CONFIG = PACKAGE / "config"

# What each QoS profile of the nodes (qos.SENSOR, ...) offers, in RViz's words:
# (Reliability Policy, Durability Policy).
OFFERED = {
    "SENSOR": ("Best Effort", "Volatile"),
    "MAP": ("Reliable", "Transient Local"),
    "COMMAND": ("Reliable", "Volatile"),
    "CLOCK": ("Best Effort", "Volatile"),
}
# create_publisher(Type, "/topic", qos.PROFILE), or a node base class's helper of the same shape
DISPLAYED_TYPE = {  # RViz display -> the message type it shows
    "Map": "OccupancyGrid",
    "Image": "Image",
    "MarkerArray": "MarkerArray",
    "Path": "Path",
    "Odometry": "Odometry",
}
PUBLISHER = re.compile(r"\w*publisher\(\s*(\w+),\s*\"(/[^\"]+)\",\s*qos\.(\w+)")


def published() -> dict[str, tuple[str, str]]:
    """Topic -> (message type, QoS profile name) of every publisher in the nodes' source."""
    topics: dict[str, tuple[str, str]] = {}
    for node in sorted(SRC.glob("*/*/*_node.py")):
        for msg_type, topic, profile in PUBLISHER.findall(node.read_text()):
            topics[topic] = (msg_type, profile)
    return topics


def rviz_displays(displays: list[dict]) -> list[dict]:
    out = []
    for d in displays:
        out += rviz_displays(d.get("Displays", [])) if d.get("Class") == "rviz_common/Group" else [d]
    return out


def rviz_topics() -> dict[str, dict]:
    config = yaml.safe_load((CONFIG / "avgen.rviz").read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "odom"
    return {d["Topic"]["Value"]: d for d in rviz_displays(manager["Displays"]) if "Topic" in d}


def foxglove_topics() -> set[str]:
    layout = json.loads((CONFIG / "avgen.foxglove.json").read_text())
    panels = layout["configById"]
    topics: set[str] = set()
    for panel_id, panel in panels.items():
        kind = panel_id.split("!")[0]
        if kind == "3D":
            assert panel["followTf"] == "odom"
            topics |= set(panel["topics"])
        elif kind == "Image":
            topics.add(panel["imageMode"]["imageTopic"])
        elif kind == "Plot":
            topics |= {p["value"].split(".")[0] for p in panel["paths"]}
    placed = json.dumps(layout["layout"])
    assert all(panel_id in placed for panel_id in panels)  # every panel is in the layout
    return topics


def test_the_nodes_publish_what_the_visualisations_show() -> None:
    topics = published()
    assert {"/avgen/scene_map", "/avgen/occupancy", "/odom", "/camera/depth/image_raw"} <= set(topics)
    assert {profile for _, profile in topics.values()} <= set(OFFERED), "a QoS profile this test does not know"


def test_rviz_config_shows_stack_topics_with_their_qos() -> None:
    topics, displays = published(), rviz_topics()
    expected = {
        "/avgen/scene_map": "Map",
        "/avgen/occupancy": "Map",
        "/camera/depth/image_raw": "Image",
        "/avgen/markers": "MarkerArray",
        "/avgen/trajectory": "Path",
        "/odom": "Odometry",
    }
    for topic, display in expected.items():
        assert displays[topic]["Class"] == f"rviz_default_plugins/{display}", topic
    for topic, display in displays.items():
        assert topic in topics, f"{topic}: no node publishes it"
        plugin = display["Class"].removeprefix("rviz_default_plugins/")
        assert topics[topic][0] == DISPLAYED_TYPE[plugin], f"{topic}: a {plugin} display of a {topics[topic][0]}"
        reliability, durability = OFFERED[topics[topic][1]]
        qos = display["Topic"]
        assert (qos["Reliability Policy"], qos["Durability Policy"]) == (reliability, durability), topic
        assert qos["History Policy"] == "Keep Last" and qos["Depth"] >= 1, topic


def test_foxglove_layout_names_the_same_topics() -> None:
    topics = foxglove_topics()
    assert topics - set(published()) == set(), "topics no node publishes"
    assert set(rviz_topics()) <= topics
    assert "/avgen/episode" in topics


def test_setup_installs_the_visualisation_configs(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: seen.update(kwargs))
    monkeypatch.chdir(PACKAGE)
    runpy.run_path(str(PACKAGE / "setup.py"))
    installed = dict(seen["data_files"])["share/avgen_bringup/config"]
    assert {"config/avgen.rviz", "config/avgen.foxglove.json", "config/sim_node.yaml"} <= set(installed)
