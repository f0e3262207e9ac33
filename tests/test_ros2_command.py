"""The workspace's `ros2` command: run / pkg / interface verbs with ros2cli's formats and errors."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROS2 = ROOT / "tools" / "bin" / "ros2"
PYTHON_PACKAGES = ("avgen_sim", "avgen_perception", "avgen_planner", "avgen_policy", "avgen_bringup")


def ros2(*args: str, env: dict | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROS2), *args], capture_output=True, text=True, timeout=timeout, env=env)


def executables() -> dict[str, list[str]]:
    out = ros2("pkg", "executables").stdout.splitlines()
    found: dict[str, list[str]] = {}
    for line in out:
        pkg, exe = line.split(" ", 1)
        found.setdefault(pkg, []).append(exe)
    return found


def test_pkg_list_contains_the_workspace():
    result = ros2("pkg", "list")
    assert result.returncode == 0
    names = result.stdout.split()
    assert names == sorted(names)
    for pkg in ("avgen_msgs", *PYTHON_PACKAGES, "rclpy", "std_msgs"):
        assert pkg in names


def test_every_python_package_installs_executables_under_lib_pkg():
    found = executables()
    for pkg in PYTHON_PACKAGES:
        assert found.get(pkg), f"{pkg} has no executable in lib/{pkg}"
    full = ros2("pkg", "executables", "avgen_bringup", "--full-path").stdout.split()
    assert all(Path(p).parent.name == "avgen_bringup" and Path(p).parent.parent.name == "lib" for p in full)


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_run_finds_an_executable_of_each_package(package: str):
    exe = sorted(executables()[package])[0]
    result = ros2("run", package, exe, "--help")
    assert result.returncode == 0, result.stderr
    assert "usage" in result.stdout.lower()


def test_run_passes_arguments_and_exit_code():
    result = ros2("run", "avgen_bringup", "doctor", "--json")
    assert result.returncode == 0, result.stdout + result.stderr
    assert '"name": "dds"' in result.stdout


def test_run_unknown_package_gives_ros2cli_message():
    result = ros2("run", "no_such_package", "x")
    assert result.returncode == 1
    assert result.stderr.strip() == "Package 'no_such_package' not found"
    assert "Traceback" not in result.stderr


def test_run_unknown_executable_gives_ros2cli_message():
    result = ros2("run", "avgen_sim", "no_such_executable")
    assert result.returncode == 1
    assert result.stderr.strip() == "No executable found"


def test_pkg_executables_unknown_package():
    result = ros2("pkg", "executables", "no_such_package")
    assert result.returncode == 1
    assert result.stderr.strip() == "Package 'no_such_package' not found"


def test_interface_show_prints_the_definition():
    result = ros2("interface", "show", "avgen_msgs/msg/BinauralAudio")
    assert result.returncode == 0, result.stderr
    source = (ROOT / "src/avgen_msgs/msg/BinauralAudio.msg").read_text().rstrip("\n").splitlines()
    lines = result.stdout.rstrip("\n").splitlines()
    # The file itself, with the nested Header expanded (tab-indented) after its line.
    header_at = next(i for i, line in enumerate(source) if line.startswith("std_msgs/Header header"))
    assert lines[: header_at + 1] == source[: header_at + 1]
    assert lines[header_at + 1 : header_at + 5] == [
        "\tbuiltin_interfaces/Time stamp",
        "\t\tint32 sec",
        "\t\tuint32 nanosec",
        "\tstring frame_id",
    ]
    assert lines[header_at + 5 :] == source[header_at + 1 :]


def test_interface_show_no_comments_is_the_bare_definition():
    result = ros2("interface", "show", "avgen_msgs/msg/DiscreteAction", "--no-comments")
    assert result.stdout.splitlines() == [
        "uint8 STOP = 0",
        "uint8 MOVE_FORWARD = 1",
        "uint8 TURN_LEFT = 2",
        "uint8 TURN_RIGHT = 3",
        "std_msgs/Header header",
        "\tbuiltin_interfaces/Time stamp",
        "\t\tint32 sec",
        "\t\tuint32 nanosec",
        "\tstring frame_id",
        "uint8 action",
    ]


def test_interface_show_service_keeps_separator():
    lines = ros2("interface", "show", "avgen_msgs/srv/ResetEpisode", "--no-comments").stdout.splitlines()
    assert "---" in lines
    assert lines[lines.index("---") + 1] == "bool success"


def test_interface_list_has_ros2cli_shape():
    lines = ros2("interface", "list").stdout.splitlines()
    assert lines[0] == "Messages:"
    assert "Services:" in lines and "Actions:" in lines
    assert "    avgen_msgs/msg/BinauralAudio" in lines
    srv = lines.index("Services:")
    assert "    avgen_msgs/srv/ResetEpisode" in lines[srv:]
    only = ros2("interface", "list", "-s").stdout.splitlines()
    assert only[0] == "Services:" and "Messages:" not in only


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("no_such_pkg/msg/Foo", "Unknown package 'no_such_pkg'"),
        ("avgen_msgs/msg/NoSuchType", "Could not find the interface"),
        ("avgen_msgs", "Invalid name 'avgen_msgs'"),
    ],
)
def test_interface_show_unknown_type_is_a_clear_error(name: str, message: str):
    result = ros2("interface", "show", name)
    assert result.returncode == 1
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr


def test_a_real_ros2cli_on_path_is_never_shadowed(tmp_path: Path):
    fake = tmp_path / "bin" / "ros2"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\necho real-ros2cli\n")
    fake.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k not in ("AVGEN_ENV_SOURCED",)}
    env["PATH"] = f"{fake.parent}:/usr/bin:/bin"
    script = f"source {ROOT}/activate >/dev/null 2>&1; command -v ros2; ros2"
    result = subprocess.run(["bash", "-c", script], capture_output=True, text=True, env=env, timeout=30)
    assert result.stdout.split() == [str(fake), "real-ros2cli"]
    # Without a real one, the workspace's ros2 is the one found.
    env["PATH"] = "/usr/bin:/bin"
    result = subprocess.run(
        ["bash", "-c", f"source {ROOT}/activate >/dev/null 2>&1; command -v ros2"],
        capture_output=True,
        text=True,
        env=env,
        timeout=30,
    )
    assert result.stdout.strip() == str(ROS2)


def test_run_passes_sigterm_on_to_the_executable(tmp_path: Path):
    """`kill` of `ros2 run` must not leave the executable running on its own."""
    import signal
    import time

    pidfile = tmp_path / "pid"
    script = tmp_path / "sleeper.py"  # stands in for a long-running executable (a node, a training run)
    script.write_text(f"import os, time\nopen({str(pidfile)!r}, 'w').write(str(os.getpid()))\ntime.sleep(120)\n")
    sleeper = f"python3 {script}"
    wrapper = subprocess.Popen([str(ROS2), "run", "--prefix", sleeper, "avgen_bringup", "doctor"])
    try:
        deadline = time.monotonic() + 30
        while not (pidfile.exists() and pidfile.read_text()) and time.monotonic() < deadline:
            time.sleep(0.05)
        child = int(pidfile.read_text())
        wrapper.send_signal(signal.SIGTERM)
        assert wrapper.wait(timeout=30) == 128 + signal.SIGTERM
        deadline = time.monotonic() + 10
        while Path(f"/proc/{child}").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not Path(f"/proc/{child}").exists(), "the executable outlived ros2 run"
    finally:
        wrapper.kill()
