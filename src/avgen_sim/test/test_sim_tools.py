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
    for key in ("steps_per_second", "depth_ms", "scene_build_ms", "steps_per_second_uncached", "grid_graph_ms"):
        assert figures[key] > 0
        assert figures["reference"][key] > 0  # the reference path measured in the same run
        assert figures["speedup"][key] > 0
    assert figures["kernels"] == "compiled" and figures["kernel_warm_up_s"] >= 0
    assert figures["speedup"]["depth_ms"] == round(figures["reference"]["depth_ms"] / figures["depth_ms"], 2)
    # the acoustic map's chain per cold pose, stage by stage, on both paths
    for stage in ("brir", "folded_spectrum", "render", "intensity"):
        key = f"heard_chain_{stage}_ms"
        assert figures[key] > 0 and figures["reference"][key] > 0 and figures["speedup"][key] > 0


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


def test_render_rir_writes_a_two_channel_wav_and_reports_json(tmp_path):
    import soundfile

    out = tmp_path / "rir.wav"
    result = run(
        "render_rir",
        "--scene",
        "home-v1-00069",
        "--source",
        "7",
        "5",
        "--listener",
        "2",
        "10",
        "--heading",
        "90",
        "--out",
        str(out),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    data, rate = soundfile.read(out)
    assert rate == 16000 and data.shape[1] == 2 and data.shape[0] == info["samples"]
    assert abs(info["arrival_time_s"] - info["path_length_m"] / 343.0) < 2e-3
    assert info["rt60_eyring_s"] > 0.1 and info["level_db"] < 40


def test_render_audio_and_sounds_tools(tmp_path):
    import soundfile

    out = tmp_path / "heard.wav"
    result = run(
        "render_audio",
        "--scene",
        "home-v1-00069",
        "--source",
        "7",
        "5",
        "--listener",
        "8",
        "5",
        "--sound",
        "telephone_2",
        "--seconds",
        "2",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    data, rate = soundfile.read(out)
    assert rate == 16000 and data.shape == (32000, 2)
    listing = run("sounds")
    assert listing.returncode == 0 and len(listing.stdout.splitlines()) == 102


def test_render_rir_refuses_a_source_outside_the_scene(tmp_path):
    result = run(
        "render_rir",
        "--scene",
        "home-v1-00069",
        "--source",
        "70",
        "5",
        "--listener",
        "2",
        "10",
        "--out",
        str(tmp_path / "x.wav"),
    )
    assert result.returncode == 1
    assert "sound source (70.00, 5.00) is outside scene home-v1-00069" in result.stderr
    assert "Traceback" not in result.stderr
