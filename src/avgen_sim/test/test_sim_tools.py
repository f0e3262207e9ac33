"""The avgen_sim command-line tools, run as users run them."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

ROS2 = Path(__file__).resolve().parents[3] / "tools" / "bin" / "ros2"


def run(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROS2), "run", "avgen_sim", *args], capture_output=True, text=True, timeout=timeout)


def test_benchmark_prints_json_figures():
    result = run("benchmark", "--quick", "--envs", "8")
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    for key in ("steps_per_second", "depth_ms", "scene_build_ms", "steps_per_second_uncached"):
        assert figures[key] > 0


def test_show_scene_writes_a_png(tmp_path):
    out = tmp_path / "scene.png"
    result = run(
        "show_scene", "--episode", "test_unheard/3", "--out", str(out), "--save-scene", str(tmp_path / "s.json")
    )
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = run("show_scene", "--scene", str(tmp_path / "s.json"), "--out", str(tmp_path / "again.png"))
    assert again.returncode == 0, again.stderr


def test_bad_scene_is_one_line_error():
    result = run("show_scene", "--scene", "/no/such/map.yaml", "--out", "/tmp/x.png")
    assert result.returncode == 1
    assert result.stderr.strip().count("\n") == 0
    assert "cannot read map YAML" in result.stderr and "Traceback" not in result.stderr
