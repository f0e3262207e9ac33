"""Point the ROS wheels' exported CMake files at this venv's Python and NumPy headers.

The PyPI ROS 2 Jazzy wheels were built in a manylinux container and their exported CMake
targets hard-code that container's include directories (``/opt/python/cp311-cp311/...``).
``rosidl_generate_interfaces`` then fails to find ``Python.h``. This rewrites those strings in
``<venv>/share/**/*.cmake`` to the real paths. Idempotent: a second run changes nothing.
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

BUILD_PYTHON = "/opt/python/cp311-cp311"
BUILD_PY_INCLUDE = f"{BUILD_PYTHON}/include/python3.11"
BUILD_NUMPY_INCLUDE = f"{BUILD_PYTHON}/lib/python3.11/site-packages/numpy/_core/include"


def fix(venv: Path) -> int:
    """Rewrite the hard-coded include paths under ``venv/share``; return the files changed."""
    import numpy  # the venv's numpy: this script runs with the venv's interpreter

    py_include = sysconfig.get_paths()["include"]
    np_include = numpy.get_include()
    if not Path(py_include, "Python.h").is_file():
        raise SystemExit(f"Python headers not found at {py_include}; install the python3.11 dev headers")
    changed = 0
    share = venv / "share"
    if not share.is_dir():
        raise SystemExit(f"{share} does not exist: are the ROS wheels installed in {venv}?")
    for path in share.rglob("*.cmake"):
        text = path.read_text(errors="surrogateescape")
        if BUILD_PYTHON not in text:
            continue
        # The NumPy path first: it contains the Python prefix.
        new = text.replace(BUILD_NUMPY_INCLUDE, np_include).replace(BUILD_PY_INCLUDE, py_include)
        if new != text:
            path.write_text(new, errors="surrogateescape")
            changed += 1
    return changed


def main() -> None:
    if len(sys.argv) != 2:
        raise SystemExit("usage: fix_cmake_paths.py VENV")
    changed = fix(Path(sys.argv[1]))
    print(f"ok ({changed} files rewritten)" if changed else "ok (nothing to rewrite)")


if __name__ == "__main__":
    main()
