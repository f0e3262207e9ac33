"""Packages and their executables, found through the ament index exactly as ros2cli does."""

from __future__ import annotations

import os

from ament_index_python import PackageNotFoundError, get_package_prefix, get_packages_with_prefixes


class PackageNotFound(Exception):
    def __init__(self, package_name: str) -> None:
        super().__init__(package_name)
        self.package_name = package_name


class MultipleExecutables(Exception):
    def __init__(self, paths: list[str]) -> None:
        super().__init__(paths)
        self.paths = paths


def package_names() -> list[str]:
    return sorted(get_packages_with_prefixes())


def prefix_of(package_name: str) -> str | None:
    try:
        return get_package_prefix(package_name)
    except (PackageNotFoundError, ValueError):
        return None


def executable_paths(package_name: str) -> list[str]:
    """Every executable file under ``<prefix>/lib/<package>`` (hidden folders skipped)."""
    prefix = prefix_of(package_name)
    if prefix is None:
        raise PackageNotFound(package_name)
    found = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, "lib", package_name)):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for filename in sorted(filenames):
            path = os.path.join(dirpath, filename)
            if os.access(path, os.X_OK):
                found.append(path)
    return found


def executable_path(package_name: str, executable_name: str) -> str | None:
    matches = [p for p in executable_paths(package_name) if os.path.basename(p) == executable_name]
    if len(matches) > 1:
        raise MultipleExecutables(matches)
    return matches[0] if matches else None
