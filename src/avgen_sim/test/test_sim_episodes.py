"""Benchmark files: fixed, versioned, disjoint splits, valid episodes; clear errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from avgen_sim import sounds
from avgen_sim.episodes import (
    EPISODE_SPLITS,
    MIN_GEODESIC,
    MIN_RATIO,
    Episode,
    EpisodeSampler,
    benchmark_dir,
    load_episode_file,
    load_split,
    resolve,
    scene_ids,
)
from avgen_sim.errors import EpisodeError
from avgen_sim.world import SceneLibrary


@pytest.fixture(scope="module")
def library():
    return SceneLibrary()


def test_scene_splits_are_disjoint_in_the_proportions_of_matterport3d():
    train, val, test = (set(scene_ids(s)) for s in ("train", "val", "test"))
    assert (len(train), len(val), len(test)) == (59, 10, 11)
    assert not (train & val) and not (train & test) and not (val & test)


def test_sound_splits_are_73_11_18_and_disjoint_by_family():
    cat = sounds.catalogue()
    assert len(cat) >= 102 and len({s.family for s in cat}) >= 24
    fam = {split: {s.family for s in cat if s.split == split} for split in ("train", "val", "test")}
    assert [len(sounds.split_ids(s)) for s in ("train", "val", "test")] == [73, 11, 18]
    assert not (fam["train"] & fam["val"]) and not (fam["train"] & fam["test"]) and not (fam["val"] & fam["test"])


def test_fixed_split_files_match_their_definition():
    for split, (scene_split, sound_split, count) in EPISODE_SPLITS.items():
        eps = load_split(split)
        assert len(eps) == count
        assert {e.scene_id for e in eps} == set(scene_ids(scene_split))
        assert {sounds.spec_of(e.sound_id).split for e in eps} == {sound_split}
        assert len({e.episode_id for e in eps}) == count
    unheard, heard = load_split("test_unheard"), load_split("test_heard")
    assert [(e.scene_id, e.start, e.goal, e.start_heading) for e in unheard] == [
        (e.scene_id, e.start, e.goal, e.start_heading) for e in heard
    ]


def test_manifest_checksums_match_the_scenes_the_generator_makes(library):
    man = json.loads((benchmark_dir() / "manifest.json").read_text())
    for split in ("val", "test"):
        for sid, checksum in man["scenes"][split].items():
            assert library.get(sid).scene.checksum() == checksum, f"{sid} changed: bump the benchmark version"


def test_every_benchmark_episode_is_valid(library):
    for split in ("val_unheard", "test_unheard"):
        for ep in load_split(split):
            res = resolve(ep, library)
            g = res.entry.graph
            assert ep.geodesic > MIN_GEODESIC and ep.geodesic > MIN_RATIO * ep.euclidean
            assert g.geodesic(res.start_node, res.goal_node) == pytest.approx(ep.geodesic)
            assert ep.oracle_actions == g.oracle_actions_to(res.goal_node)[res.start_node, ep.start_heading] + 1


def test_most_goals_are_out_of_sight(library):
    eps = load_split("test_unheard")
    share = np.mean([not e.goal_in_sight for e in eps])
    assert share > 0.5


def test_make_benchmark_check_passes():
    result = subprocess.run(
        [sys.executable, "-m", "avgen_sim.tools.make_benchmark", "--check"], capture_output=True, text=True, timeout=900
    )
    assert result.returncode == 0, result.stderr
    assert "up to date" in result.stdout


def test_training_sampler_is_deterministic_and_filtered(library):
    a = EpisodeSampler(library, scene_ids("train")[:3], sounds.split_ids("train"), seed=5)
    b = EpisodeSampler(library, scene_ids("train")[:3], sounds.split_ids("train"), seed=5)
    ea, eb = [a.sample() for _ in range(20)], [b.sample() for _ in range(20)]
    assert ea == eb
    assert all(e.geodesic > MIN_GEODESIC and e.geodesic > MIN_RATIO * e.euclidean for e in ea)
    assert {sounds.spec_of(e.sound_id).split for e in ea} == {"train"}


def test_unreachable_or_missing_goal_is_a_clear_error(library):
    ep = load_split("val_unheard")[0]
    bad_goal = Episode(**{**ep.__dict__, "goal": (999.0, 999.0)})
    with pytest.raises(EpisodeError, match=r"goal \(999.0, 999.0\) is not a navigable node"):
        resolve(bad_goal, library)
    # Two rooms with no door: the goal room is free space, but not connected to the start.
    from avgen_sim.scene import WALL, Scene

    boxes = np.array(
        [
            [-0.6, -0.6, 6.6, -0.5, 0, 2.5],
            [-0.6, 0.5, 6.6, 0.6, 0, 2.5],
            [-0.6, -0.6, -0.5, 0.6, 0, 2.5],
            [6.5, -0.6, 6.6, 0.6, 0, 2.5],
            [3.45, -0.6, 3.55, 0.6, 0, 2.5],
        ]
    )
    lib = SceneLibrary()
    lib.add(Scene("split", (-0.6, -0.6, 6.6, 0.6), 2.5, boxes, np.full(5, WALL), ["wall"] * 5))
    lonely = Episode("x/0", "split", (0.0, 0.0), 0, (6.0, 0.0), "telephone_1", 6.0, 6.0, 7, False)
    with pytest.raises(EpisodeError, match=r"x/0: goal \(6.0, 0.0\) is unreachable: it lies in a part of split"):
        resolve(lonely, lib)


def test_episode_file_errors(tmp_path):
    with pytest.raises(EpisodeError, match="cannot read episode file"):
        load_episode_file(tmp_path / "none.json")
    bad = tmp_path / "v0.json"
    bad.write_text(json.dumps({"format": "avgen-episodes", "version": "v0", "episodes": []}))
    with pytest.raises(EpisodeError, match="version 'v0' is not supported"):
        load_episode_file(bad)
    with pytest.raises(EpisodeError, match="unknown episode split 'nope'"):
        load_split("nope")
