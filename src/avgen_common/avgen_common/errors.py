"""The error every package raises for bad input: each names the input at fault and what is
wrong with it. Command-line tools and nodes catch :class:`AvgenError` and print its message as
one line (no traceback)."""

from __future__ import annotations


class AvgenError(Exception):
    """Base of every error a user can cause by giving us bad input."""


def in_file(path: object, problem: str) -> str:
    """The message format every loader uses: ``<file>: <problem>``."""
    return f"{path}: {problem}"


class MessageError(AvgenError, ValueError):
    """A message (or service request) a node cannot use: wrong shape, encoding, range or values.
    Nodes drop it with a rate-limited warning naming the reason. A ValueError too, so callers
    that caught the conversions' ValueError keep working."""
