"""A library of scenes with everything derived from them, built lazily and cached.

Scene ids: ``home-v1-00042`` is the procedural home of seed 42; a path ending in ``.yaml`` is a
map_server map; a path ending in ``.json`` is a saved scene file. Each entry holds the scene,
its navigation graph and its depth renderer, so training, evaluation and the sim node share one
definition of a scene.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from avgen_sim.depth import DepthCamera, DepthRenderer
from avgen_sim.errors import SceneError
from avgen_sim.homes import GENERATOR, generate_home
from avgen_sim.mapserver import scene_from_map
from avgen_sim.navgraph import NavGraph, NavGraphConfig
from avgen_sim.scene import Scene

HOME_ID = re.compile(rf"^{re.escape(GENERATOR)}-(\d+)$")


def home_id(seed: int) -> str:
    return f"{GENERATOR}-{seed:05d}"


@dataclass
class SceneEntry:
    scene: Scene
    graph: NavGraph
    depth: DepthRenderer


class SceneLibrary:
    def __init__(
        self, nav: NavGraphConfig | None = None, camera: DepthCamera | None = None, map_wall_height: float = 2.5
    ) -> None:
        self.nav = nav or NavGraphConfig()
        self.camera = camera or DepthCamera()
        self.map_wall_height = map_wall_height
        self._entries: dict[str, SceneEntry] = {}

    def load_scene(self, scene_id: str) -> Scene:
        match = HOME_ID.match(scene_id)
        if match:
            return generate_home(int(match.group(1)))
        path = Path(scene_id)
        if path.suffix in (".yaml", ".yml"):
            return scene_from_map(path, wall_height=self.map_wall_height, scene_id=scene_id)
        if path.suffix == ".json":
            return Scene.load(path)
        raise SceneError(f"unknown scene id '{scene_id}': expected {GENERATOR}-<seed>, a map .yaml or a scene .json")

    def add(self, scene: Scene) -> SceneEntry:
        entry = SceneEntry(scene, NavGraph(scene, self.nav), DepthRenderer(scene, self.camera))
        self._entries[scene.scene_id] = entry
        return entry

    def get(self, scene_id: str) -> SceneEntry:
        entry = self._entries.get(scene_id)
        if entry is None:
            scene = self.load_scene(scene_id)
            entry = SceneEntry(scene, NavGraph(scene, self.nav), DepthRenderer(scene, self.camera))
            self._entries[scene_id] = entry
        return entry

    def __contains__(self, scene_id: str) -> bool:
        return scene_id in self._entries

    def ids(self) -> list[str]:
        return list(self._entries)
