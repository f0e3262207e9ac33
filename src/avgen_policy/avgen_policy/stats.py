"""Confidence intervals for the tables: Wilson for success rates, bootstrap for the rest."""

from __future__ import annotations

import numpy as np

Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion (well behaved at 0 and 1)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (float(max(0.0, centre - half)), float(min(1.0, centre + half)))


def bootstrap(values, n_resamples: int = 2000, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean (seeded: the same data give the same interval)."""
    x = np.asarray(values, dtype=np.float64)
    if len(x) == 0:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), size=(n_resamples, len(x)))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, 1 - (1 - level) / 2])
    return (float(lo), float(hi))


def summarise(rows: list[dict]) -> dict:
    """The metric summary of per-episode rows: mean and 95 % interval per metric."""
    out: dict = {"episodes": len(rows)}
    if not rows:
        return out
    succ = [r["success"] for r in rows]
    out["sr"] = {"mean": float(np.mean(succ)), "ci95": list(wilson(int(np.sum(succ)), len(succ)))}
    for key in ("spl", "sna", "soft_spl", "distance_to_goal", "num_actions"):
        vals = [r[key] for r in rows]
        out[key] = {"mean": float(np.mean(vals)), "ci95": list(bootstrap(vals))}
    return out


def format_interval(metric: dict, scale: float = 1.0, digits: int = 1) -> str:
    """``"mean [lo, hi]"`` of one entry of :func:`summarise` (``{"mean", "ci95"}``), each number times
    ``scale`` (100 for percent) with ``digits`` decimals: the cell of every results table."""
    lo, hi = metric["ci95"]
    return f"{metric['mean'] * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"
