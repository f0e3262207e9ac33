"""`make setup`: idempotent when nothing changed, and a failing step says which and why."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AVGEN_", "_ROS_WHEELS"))}
    env.update(extra)
    return env


def _work_marks() -> dict[str, int]:
    """Modification times of what a step that does work writes: pip's site-packages, the
    requirements stamp, colcon's build stamp and its log folder."""
    site = next((ROOT / ".venv/lib").glob("python3.11/site-packages"))
    paths = [site, ROOT / ".venv/.avgen-requirements.sha256", ROOT / "install/.avgen-build.sha256", ROOT / "log"]
    # (Numba's kernel cache is left out: a test worker may add a specialisation to it meanwhile.)
    return {str(p): p.stat().st_mtime_ns for p in paths}


def test_second_setup_does_nothing():
    """A warm set-up redoes no step. Checked by what the steps would write, not by the wall
    clock: a loaded or slower machine takes longer without doing more."""
    before = _work_marks()
    result = subprocess.run(
        [str(ROOT / "tools/setup.sh")], capture_output=True, text=True, env=_clean_env(), timeout=300
    )
    assert result.returncode == 0, result.stdout + result.stderr
    lines = [line for line in result.stdout.splitlines() if line.startswith("setup: [")]
    assert len(lines) == 6
    assert "(exists)" in lines[1]
    assert "(up to date)" in lines[2]
    assert "(nothing to rewrite)" in lines[3]
    assert "(up to date)" in lines[4]
    assert "compiled kernels ... ok (" in lines[5]
    assert _work_marks() == before, "a warm set-up reinstalled or rebuilt something"


def test_broken_requirement_fails_with_one_clear_line(tmp_path: Path):
    req = tmp_path / "requirements.txt"
    req.write_text("avgen-no-such-distribution==0.0.1\n")
    env = _clean_env(AVGEN_VENV=str(tmp_path / "venv"), AVGEN_REQUIREMENTS=str(req), AVGEN_SKIP_BUILD="1")
    result = subprocess.run(["make", "-s", "setup"], cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode != 0
    ours = [line for line in result.stderr.splitlines() if line.startswith("setup:")]
    assert len(ours) == 1, result.stderr
    assert ours[0].startswith("setup: step 'install pinned requirements (requirements.txt)' failed: pip: ")
    assert "avgen-no-such-distribution==0.0.1" in ours[0]
    assert "Traceback" not in result.stderr + result.stdout
    assert result.stdout.splitlines()[-1].endswith("... FAILED")


def test_missing_interpreter_is_named(tmp_path: Path):
    env = _clean_env(AVGEN_PYTHON="python3.11-does-not-exist", AVGEN_VENV=str(tmp_path / "venv"))
    result = subprocess.run([str(ROOT / "tools/setup.sh")], capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 1
    assert result.stderr.strip() == (
        "setup: step 'find Python 3.11' failed: 'python3.11-does-not-exist' not found on PATH; "
        "install Python 3.11 or set AVGEN_PYTHON"
    )
