"""map_server maps: read exactly as nav2_map_server, round-trip through a scene, clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from avgen_sim.errors import SceneError
from avgen_sim.mapserver import merge_cells, occupancy_of_scene, read_map_yaml, read_occupancy, scene_from_map
from avgen_sim.navgraph import NavGraph, NavGraphConfig

MAPS = Path(__file__).resolve().parents[3].parent / "shared" / "maps"


def write_map(
    tmp_path: Path, pixels: np.ndarray, mode: str | None = "trinary", negate=0, suffix=".pgm", extra: str = ""
) -> Path:
    image = tmp_path / f"map{suffix}"
    Image.fromarray(pixels).save(image)
    text = f"image: {image.name}\nresolution: 0.1\norigin: [-1.0, 2.0, 0.0]\nnegate: {negate}\n"
    text += "occupied_thresh: 0.65\nfree_thresh: 0.196\n" + (f"mode: {mode}\n" if mode else "") + extra
    yaml_path = tmp_path / "map.yaml"
    yaml_path.write_text(text)
    return yaml_path


def test_trinary_thresholds_negate_and_row_order(tmp_path):
    px = np.array([[0, 254, 205], [100, 60, 254]], dtype=np.uint8)  # row 0 = top of the map
    grid = read_occupancy(read_map_yaml(write_map(tmp_path, px)))
    # occ = 1 - shade: 0 -> 1.0 occupied, 254 -> 0.004 free, 205 -> 0.196 unknown (not < 0.196)
    # 100 -> 0.608 unknown, 60 -> 0.765 occupied.
    assert grid.tolist() == [[-1, 100, 0], [100, 0, -1]]  # rows flipped: data row 0 = bottom
    neg = read_occupancy(read_map_yaml(write_map(tmp_path, px, negate=1)))  # occ = shade
    assert neg.tolist() == [[-1, -1, 100], [0, 100, 100]]


def test_scale_and_raw_modes(tmp_path):
    px = np.array([[0, 254, 150]], dtype=np.uint8)
    scale = read_occupancy(read_map_yaml(write_map(tmp_path, px, mode="scale")))
    occ = 1 - 150 / 255
    assert scale.tolist() == [[100, 0, int(np.rint((occ - 0.196) / (0.65 - 0.196) * 100))]]
    raw = read_occupancy(read_map_yaml(write_map(tmp_path, np.array([[0, 42, 100, 200]], dtype=np.uint8), mode="raw")))
    assert raw.tolist() == [[0, 42, 100, -1]]


def test_trinary_png_with_alpha_averages_opacity(tmp_path):
    px = np.array([[[0, 0, 0, 255], [255, 255, 255, 255], [255, 255, 255, 0]]], dtype=np.uint8)
    grid = read_occupancy(read_map_yaml(write_map(tmp_path, px, suffix=".png")))
    # transparent white: shade = (1 + 1 + 1 + 0) / 4 = 0.75 -> occ 0.25: unknown
    assert grid.tolist() == [[100, 0, -1]]


def test_negate_as_bool_and_default_mode(tmp_path):
    px = np.array([[0, 254]], dtype=np.uint8)
    meta = read_map_yaml(write_map(tmp_path, px, mode=None, negate="false"))
    assert meta.mode == "trinary" and meta.negate is False


def test_merge_cells_covers_exactly():
    rng = np.random.default_rng(0)
    mask = rng.random((40, 55)) < 0.3
    mask[5:20, 10:30] = True
    rects = merge_cells(mask)
    cover = np.zeros_like(mask, dtype=int)
    for r0, c0, r1, c1 in rects:
        cover[r0:r1, c0:c1] += 1
    assert np.array_equal(cover, mask.astype(int))  # disjoint and exact


def test_synthetic_map_becomes_a_scene_with_walls_of_the_given_height(tmp_path):
    px = np.full((40, 50), 254, dtype=np.uint8)
    px[0, :] = px[-1, :] = 0
    px[:, 0] = px[:, -1] = 0
    px[10:30, 24:26] = 0  # a wall in the middle
    scene = scene_from_map(write_map(tmp_path, px), wall_height=1.8)
    assert scene.bounds == pytest.approx((-1.0, 2.0, 4.0, 6.0))
    assert np.allclose(scene.boxes[:, 5], 1.8)
    grid = read_occupancy(read_map_yaml(tmp_path / "map.yaml"))
    assert np.array_equal(occupancy_of_scene(scene), np.where(grid >= 65, 100, 0))
    graph = NavGraph(scene, NavGraphConfig(grid_size=0.5))
    assert graph.num_nodes > 10


@pytest.mark.skipif(not MAPS.is_dir(), reason="../shared/maps (Nav2's maps) not present in this checkout")
@pytest.mark.parametrize("name", ["tb3_sandbox", "warehouse"])
def test_real_nav2_maps_round_trip(name: str):
    yaml_path = MAPS / f"{name}.yaml"
    scene = scene_from_map(yaml_path)
    grid = read_occupancy(read_map_yaml(yaml_path))
    blocked = (grid >= 65) | (grid == -1)
    assert np.array_equal(occupancy_of_scene(scene) == 100, blocked)
    assert len(scene.boxes) < 0.05 * blocked.sum()  # merged into rectangles
    graph = NavGraph(scene, NavGraphConfig(grid_size=0.5))
    assert graph.num_nodes > 50


@pytest.mark.parametrize(
    ("yaml_text", "message"),
    [
        ("image: m.pgm\nresolution: [1\n", "not valid YAML"),
        ("resolution: 0.05\norigin: [0, 0, 0]\n", "missing required key 'image'"),
        ("image: m.pgm\nresolution: -1\norigin: [0,0,0]\n", "resolution must be positive"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n", "should have 3 elements"),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0,0,0]\nnegate: 0\noccupied_thresh: 0.2\nfree_thresh: 0.5\n",
            "free_thresh < occupied_thresh",
        ),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0,0,0]\nnegate: maybe\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
            "key 'negate' has the wrong type",
        ),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0,0,0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n"
            "mode: fancy\n",
            "mode must be one of",
        ),
        ("- just a list\n", "must be a mapping"),
    ],
)
def test_malformed_yaml_names_the_file_and_problem(tmp_path, yaml_text: str, message: str):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml_text)
    with pytest.raises(SceneError, match=message) as info:
        scene_from_map(path)
    assert str(path) in str(info.value)


def test_missing_yaml_and_missing_or_corrupt_image(tmp_path):
    with pytest.raises(SceneError, match="cannot read map YAML"):
        scene_from_map(tmp_path / "none.yaml")
    good = write_map(tmp_path, np.full((5, 5), 254, dtype=np.uint8))
    (tmp_path / "map.pgm").unlink()
    with pytest.raises(SceneError, match=r"map\.pgm: map image not found"):
        scene_from_map(good)
    (tmp_path / "map.pgm").write_bytes(b"P5 garbage")
    with pytest.raises(SceneError, match=r"map\.pgm: cannot read map image"):
        scene_from_map(good)


def test_a_huge_image_header_is_refused_before_decoding(tmp_path):
    """A PGM whose header claims 30000 x 30000 pixels (and holds 16 bytes): one clear line, no
    decompression-bomb traceback and no 900 MB allocation."""
    good = write_map(tmp_path, np.full((5, 5), 254, dtype=np.uint8))
    (tmp_path / "map.pgm").write_bytes(b"P5\n30000 30000\n255\n" + bytes(16))
    with pytest.raises(SceneError, match=r"map\.pgm: map image is too large \(.*900000000 pixels.*\): crop"):
        scene_from_map(good)
    (tmp_path / "map.pgm").write_bytes(b"P5\n6000 6000\n255\n" + bytes(16))  # under PIL's limit, over ours
    with pytest.raises(SceneError, match=r"map\.pgm: map image is 6000 x 6000 pixels, more than the 25 M"):
        scene_from_map(good)


def test_map_without_free_space(tmp_path):
    path = write_map(tmp_path, np.zeros((6, 6), dtype=np.uint8))
    with pytest.raises(SceneError, match="the map has no free cells"):
        scene_from_map(path)
