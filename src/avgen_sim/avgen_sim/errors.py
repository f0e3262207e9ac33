"""Errors of the simulator core: each names the input at fault and what is wrong with it.

Command-line tools catch :class:`AvgenError` and print its message as one line (no traceback).
"""

from __future__ import annotations

from avgen_common.errors import AvgenError, in_file

__all__ = ["AvgenError", "EpisodeError", "SceneError", "SoundError", "in_file"]


class SceneError(AvgenError):
    """A scene, scene file or map cannot be loaded or used."""


class EpisodeError(AvgenError):
    """An episode or benchmark file is invalid (e.g. its goal is unreachable)."""


class SoundError(AvgenError):
    """A sound file or sound folder cannot be used."""
