"""Interface discovery (the ``rosidl_interfaces`` ament resource) and definition printing.

rosidl_runtime_py is not among the PyPI ROS wheels, so this reimplements the part of it that
``ros2 interface`` needs, with the same lookup rules and error messages.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

from ament_index_python import get_resource, get_resources, has_resource
from rosidl_adapter.parser import (
    ACTION_REQUEST_RESPONSE_SEPARATOR,
    SERVICE_REQUEST_RESPONSE_SEPARATOR,
    parse_message_string,
)

KIND_SUFFIXES = {"msg": (".msg", ".idl"), "srv": (".srv", ".idl"), "action": (".action", ".idl")}


def interfaces_by_package(kind: str | None = None, packages: list[str] | None = None) -> dict[str, list[str]]:
    """``{package: ["msg/Name", ...]}`` for packages that generate interfaces (of ``kind``)."""
    names = packages if packages else sorted(get_resources("rosidl_interfaces"))
    out: dict[str, list[str]] = {}
    for package in names:
        if not has_resource("packages", package):
            raise LookupError(f"Unknown package '{package}'")
        try:
            content, _ = get_resource("rosidl_interfaces", package)
        except LookupError:
            continue
        found = set()
        for entry in content.splitlines():
            if "_" in entry:  # hidden (generated service event / action helper) interfaces
                continue
            namespace = entry.split("/", 1)[0]
            if kind is not None and (namespace != kind or not entry.endswith(KIND_SUFFIXES[kind])):
                continue
            found.add(entry.rsplit(".", 1)[0])
        if found:
            out[package] = sorted(found)
    return out


def interface_path(name: str) -> str:
    """Path of the definition file of ``pkg/msg/Name`` (suffix inferred from the namespace)."""
    parts = name.split("/")
    if len(parts) < 2:
        raise ValueError(f"Invalid name '{name}'. Expected at least two parts separated by '/'")
    if not all(parts):
        raise ValueError(f"Invalid name '{name}'. Must not contain empty parts")
    if ".." in parts:
        raise ValueError(f"Invalid name '{name}'. Must not contain '..'")
    prefix = has_resource("packages", parts[0])
    if not prefix:
        raise LookupError(f"Unknown package '{parts[0]}'")
    path = os.path.join(prefix, "share", name)
    if "." not in parts[-1]:
        with_suffix = f"{path}.{parts[-2]}"
        if os.path.exists(with_suffix):
            return with_suffix
        path += ".idl"
    if not os.path.exists(path):
        raise LookupError(f"Could not find the interface '{path}'")
    return path


def _comment_start(text: str) -> int:
    """Index of the ``#`` that starts a comment (outside quoted string values), or -1."""
    quote = None
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            return i
    return -1


class _Line:
    """One line of a definition file, parsed enough to know comments and nested types."""

    def __init__(self, package: str, name: str, text: str) -> None:
        self.text = text
        self.field = None
        cut = _comment_start(text)
        self.code = (text if cut < 0 else text[:cut]).rstrip()
        if text in (SERVICE_REQUEST_RESPONSE_SEPARATOR, ACTION_REQUEST_RESPONSE_SEPARATOR) or not self.code.strip():
            return
        spec = parse_message_string(package, name, text)
        if spec.fields:
            self.field = spec.fields[0]

    @property
    def nested_type(self) -> str | None:
        if self.field is None or "/" not in str(self.field.type):
            return None
        base = str(self.field.type).split("[", 1)[0]
        return base.replace("/", "/msg/")


def _lines(name: str) -> Iterator[_Line]:
    parts = name.split("/")
    if len(parts) != 3:
        raise ValueError(f"Invalid name '{name}'. Expected three parts separated by '/'")
    with open(interface_path(name)) as handle:
        for raw in handle:
            yield _Line(parts[0], parts[2], raw.rstrip())


def show(name: str, comments: bool = True, nested_comments: bool = False, indent: int = 0) -> Iterator[str]:
    """The lines ``ros2 interface show`` prints: the file, nested types expanded with tabs."""
    for line in _lines(name):
        text = line.text
        if not comments:
            text = line.code.strip() or None
        if text is not None:
            yield ("\t" * indent + text) if text else ""
        nested = line.nested_type
        if nested:
            yield from show(nested, nested_comments, nested_comments, indent + 1)
