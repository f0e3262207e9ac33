"""Compiled kernels of the per-step hot paths, and the one switch that turns them off.

Every hot path keeps its NumPy implementation as the reference; a Numba kernel beside it computes
the same values with far fewer Python-level calls (one call per depth image, per occupancy update,
per BRIR render, instead of dozens of small array operations). Tests compare the two.

The switch, for a whole process:

- the environment variable ``AVGEN_KERNELS`` (``compiled``, the default, or ``reference``), which
  the nodes and tools follow;
- the training key ``train.kernels`` (``auto`` follows the environment variable), which calls
  :func:`select`.

Kernels compile on first use and are cached on disk, so a later process loads them instead of
compiling again (``make setup`` compiles them all once: ``ros2 run avgen_bringup kernels``). Numba
checks a cached kernel against its own source file only, and some kernels inline helpers of
another module (``avgen_sim.geometry``'s slab test): the cache directory is therefore named after a
hash of every file that defines helpers, so an edit there starts a fresh cache. It lies in
``__pycache__`` beside this file, or under ``~/.cache/avgen`` or the temporary directory where that
is not writable (``NUMBA_CACHE_DIR`` overrides it). Numba is pinned in ``requirements.txt``; where
it cannot be imported the reference path runs, with one warning.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

from avgen_common.config import ConfigError

MODES = ("compiled", "reference")
ENV_VAR = "AVGEN_KERNELS"

_selected: str | None = None
_numba = None
_numba_missing: str | None = None


def _check(mode: str, where: str) -> str:
    if mode not in MODES:
        raise ConfigError(f"{where}: kernels must be one of {', '.join(MODES)}, not {mode!r}")
    return mode


def mode() -> str:
    """``compiled`` or ``reference``: what this process runs now."""
    if _selected is not None:
        return _selected
    chosen = _check(os.environ.get(ENV_VAR, "compiled").strip() or "compiled", ENV_VAR)
    if chosen == "compiled" and not _have_numba():
        return "reference"
    return chosen


def compiled() -> bool:
    return mode() == "compiled"


def select(choice: str | None) -> str:
    """Set this process's kernels (``None``: back to the environment variable); returns the mode."""
    global _selected
    _selected = None if choice is None else _check(choice, "kernels")
    if _selected == "compiled" and not _have_numba():
        _selected = "reference"
    return mode()


def add_argument(parser, what: str = "time") -> None:
    """The benchmarks' ``--kernels`` option: both paths in one run (the default) or one of them."""
    parser.add_argument(
        "--kernels",
        choices=["both", *MODES],
        default="both",
        help=f"{what} the compiled kernels and then the NumPy reference path in the same run and compare "
        "them (both, the default), or one of them",
    )


def _have_numba() -> bool:
    global _numba, _numba_missing
    if _numba is None and _numba_missing is None:
        try:
            import numba

            _numba = numba
            if not os.environ.get("NUMBA_CACHE_DIR"):
                numba.config.CACHE_DIR = _cache_dir()
        except ImportError as exc:  # pinned in requirements.txt: only a broken install lands here
            _numba_missing = str(exc)
            warnings.warn(
                f"numba cannot be imported ({exc}); the simulation runs on the NumPy reference path "
                "(run `make setup` to install it)",
                stacklevel=3,
            )
    return _numba is not None


_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}
_warmups: list[tuple[str, Callable[[], None]]] = []
_helpers: list[Callable] = []  # every helper, for its module's namespace (helpers call helpers)
# Modules whose helpers kernels of other modules inline: their sources name the cache directory.
SHARED_HELPER_MODULES = ("avgen_sim.geometry",)


def _cache_dir() -> str:
    """A writable directory for Numba's cache, named after the shared helpers' sources."""
    import numba

    digest = hashlib.sha256(numba.__version__.encode())
    for name in SHARED_HELPER_MODULES:
        spec = sys.modules.get(name)
        path = Path(spec.__file__) if spec is not None else Path(__file__).with_name(name.rsplit(".", 1)[-1] + ".py")
        digest.update(path.read_bytes() if path.exists() else name.encode())
    key = f"numba-{digest.hexdigest()[:16]}"
    for base in (Path(__file__).parent / "__pycache__", Path.home() / ".cache" / "avgen", Path(tempfile.gettempdir())):
        folder = base / key
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe = folder / f".write-test-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
            return str(folder)
        except OSError:
            continue
    raise RuntimeError("no writable directory for the compiled kernels' cache; set NUMBA_CACHE_DIR")


def _compile_helpers(namespace: dict) -> None:
    """Replace every :func:`helper` by a Numba function (once), in its own module and in the
    namespace of the kernel about to compile, so that kernels and helpers can call them."""
    for fn in _helpers:
        home = fn.__globals__
        if not hasattr(home.get(fn.__name__), "py_func"):
            home[fn.__name__] = _numba.njit(inline="always", **_OPTIONS)(fn)
    for name, value in list(namespace.items()):
        if getattr(value, "_avgen_helper", False) and not hasattr(value, "py_func"):
            namespace[name] = _numba.njit(inline="always", **_OPTIONS)(value)


def jit(fn: Callable) -> Callable:
    """A Numba kernel of ``fn``, compiled on its first call (and cached on disk). Floating point
    follows NumPy (``error_model='numpy'``: x / 0 is inf, not an exception), without fastmath, so a
    kernel rounds as the reference does wherever it does the same operations in the same order."""
    compiled_fn = None

    def call(*args):
        nonlocal compiled_fn
        if compiled_fn is None:
            if not _have_numba():
                raise RuntimeError(f"{fn.__name__}: compiled kernels need numba (set {ENV_VAR}=reference)")
            _compile_helpers(fn.__globals__)
            compiled_fn = _numba.njit(**_OPTIONS)(fn)
        return compiled_fn(*args)

    call.py_func = fn  # type: ignore[attr-defined]
    call.__name__ = fn.__name__
    call.__qualname__ = fn.__qualname__
    call.__doc__ = fn.__doc__
    return call


def helper(fn: Callable) -> Callable:
    """Mark a function that kernels call: it is compiled into them (plain Python until then)."""
    fn._avgen_helper = True  # type: ignore[attr-defined]
    _helpers.append(fn)
    return fn


def register_warm_up(name: str, fn: Callable[[], None]) -> None:
    """``fn`` calls each kernel of module ``name`` once on tiny inputs (compiling or loading them)."""
    if all(n != name for n, _ in _warmups):
        _warmups.append((name, fn))


def warm_up() -> dict[str, float]:
    """Compile, or load from the disk cache, every kernel of the imported modules; the seconds
    each module took (the first process on a machine compiles, later ones load)."""
    times: dict[str, float] = {}
    if not compiled():
        return times
    for name, fn in _warmups:
        t0 = time.perf_counter()
        fn()
        times[name] = round(time.perf_counter() - t0, 3)
    return times
