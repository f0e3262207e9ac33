"""Shared plumbing of the command-line tools: one-line errors, no tracebacks for bad input."""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable

from avgen_sim.errors import AvgenError


def tool(main: Callable[[list[str] | None], int | None]) -> Callable[[list[str] | None], int]:
    """Wrap a tool's ``main``: AvgenError (bad input) -> ``<prog>: error: <message>``, exit 1."""

    @functools.wraps(main)
    def wrapper(argv: list[str] | None = None) -> int:
        prog = os.path.basename(sys.argv[0]) if argv is None else main.__module__.rsplit(".", 1)[-1]
        try:
            return int(main(argv) or 0)
        except AvgenError as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print(f"{prog}: interrupted", file=sys.stderr)
            return 130

    return wrapper


def pin_to_one_core() -> int | None:
    """Run on a single CPU (benchmarks report per-core figures). Returns the CPU or None."""
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return cpu
    except (AttributeError, OSError):
        return None
