"""Heavy imports made on first use.

Importing ``scipy.signal`` costs about 1.4 s of CPU (its array-API backends load all of SciPy's
signal and stats code). Every process that imports the sound bank, the acoustics or the head
models would pay it at start-up, including those that never filter a signal: policy_node, the
stack's supervisor and every training or evaluation command that stops at a bad argument.
"""

from __future__ import annotations

from types import ModuleType


def scipy_signal() -> ModuleType:
    """``scipy.signal``, imported the first time it is needed (later calls are a dict lookup)."""
    from scipy import signal

    return signal


def scipy_sparse() -> ModuleType:
    """``scipy.sparse`` with its ``csgraph`` (about 1.3 s more: it loads ``scipy.linalg``), on first use."""
    import scipy.sparse
    import scipy.sparse.csgraph

    return scipy.sparse
