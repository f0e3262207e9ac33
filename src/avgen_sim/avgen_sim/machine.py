"""What machine a figure or a test run came from: CPU model, cores, and the numeric libraries'
versions and kernels.

Seeded runs are reproducible only on one floating-point path (BLAS, oneDNN and ATen pick their
kernels by CPU), and speeds differ by 2-3x between the machines we run on, so every benchmark's
JSON and every ``make test`` names the machine with :func:`describe` / :func:`summary`.
torch is optional here: the simulator core does not need it.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model(cpuinfo: str | None = None) -> str:
    """The CPU's model name from ``/proc/cpuinfo`` (``platform.processor()`` elsewhere)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text(errors="replace")
        except OSError:
            cpuinfo = ""
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name" and value.strip():
            return value.strip()
    return platform.processor() or platform.machine() or "unknown CPU"


def _numpy_blas() -> str:
    import numpy as np

    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        return f"{blas.get('name', '?')} {blas.get('version', '')}".strip()
    except Exception:  # show_config's layout is not an API; a missing entry is not an error
        return "unknown BLAS"


def _torch() -> dict | None:
    try:
        import torch
    except ImportError:
        return None
    backends = []
    if torch.backends.mkl.is_available():
        backends.append("MKL")
    if torch.backends.mkldnn.is_available():
        backends.append("oneDNN")
    return {
        "version": torch.__version__,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "threads": torch.get_num_threads(),
        "blas": "+".join(backends) or "none",
        "cuda": torch.cuda.is_available(),
    }


def describe() -> dict:
    """The machine as JSON-ready data."""
    import numpy as np

    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "numpy": np.__version__,
        "numpy_blas": _numpy_blas(),
        "torch": _torch(),
    }


def summary(info: dict | None = None) -> str:
    """One line for a log or a test header."""
    info = info or describe()
    line = f"{info['cpu']}, {info['cores']} cores; Python {info['python']}"
    line += f"; NumPy {info['numpy']} ({info['numpy_blas']})"
    t = info.get("torch")
    if t:
        line += f"; torch {t['version']} ({t['blas']}, ATen {t['cpu_capability']}, {t['threads']} threads)"
    return line
