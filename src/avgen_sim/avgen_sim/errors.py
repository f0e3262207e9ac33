"""Errors of the simulator core: each names the input at fault and what is wrong with it.

Command-line tools catch :class:`AvgenError` and print its message as one line (no traceback).
"""

from __future__ import annotations


class AvgenError(Exception):
    """Base of every error a user can cause by giving us bad input."""


class SceneError(AvgenError):
    """A scene, scene file or map cannot be loaded or used."""


class EpisodeError(AvgenError):
    """An episode or benchmark file is invalid (e.g. its goal is unreachable)."""


class SoundError(AvgenError):
    """A sound file or sound folder cannot be used."""


def in_file(path: object, problem: str) -> str:
    """The message format every loader uses: ``<file>: <problem>``."""
    return f"{path}: {problem}"
