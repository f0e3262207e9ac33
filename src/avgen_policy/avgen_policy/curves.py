"""Learning curves of a run folder (``train.csv``, ``val.csv``): window means, a plateau test and
a figure, so "the preset reaches its plateau" is a number anyone can recompute from the logs.

The plateau test compares window means of the per-update training reward: with windows of
``window`` updates, the run has reached its plateau when the last window improved on the one
before by at most ``tolerance`` of the whole gain from the first window to the best one. A curve
that rises at a steady rate gains about 1 / (windows - 1) of the total per window, so the default
5 % with 50-update windows asks for a clearly flattened curve. The plateau begins at the first
window whose mean comes within ``tolerance`` of the gain of the final level (the mean of the last
two windows). Per-update rewards are noisy and
correlated, so this is a rule for sizing a budget, not a significance test.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avgen_sim.errors import AvgenError


class RunLogError(AvgenError):
    """A run folder without readable training logs."""


@dataclass(frozen=True)
class RunLog:
    name: str
    train: dict[str, np.ndarray]  # column -> values, one per update
    val: dict[str, np.ndarray]  # column -> values, one per validation (may be empty)


def _columns(path: Path) -> dict[str, np.ndarray]:
    rows = list(csv.DictReader(path.read_text().splitlines()))
    if not rows:
        return {}
    out = {}
    for key in rows[0]:
        try:
            out[key] = np.array([float(r[key]) for r in rows])
        except (TypeError, ValueError):
            continue  # a non-numeric column: not a curve
    return out


def load_run(run: str | Path, name: str | None = None) -> RunLog:
    """The logs of a run folder; a clear error when there are none."""
    run = Path(run)
    path = run / "train.csv"
    if not path.is_file():
        raise RunLogError(f"{run}: no train.csv (is this a run folder written by 'train'?)")
    train = _columns(path)
    if "update" not in train or "reward" not in train:
        raise RunLogError(f"{path}: no training rows yet (need the columns 'update' and 'reward')")
    order = np.argsort(train["update"], kind="stable")
    if np.any(np.diff(train["update"][order]) == 0):
        raise RunLogError(f"{path}: an update appears twice (two trainings wrote into this folder?)")
    train = {k: v[order] for k, v in train.items()}
    val = _columns(run / "val.csv") if (run / "val.csv").is_file() else {}
    return RunLog(name or run.name, train, val)


def window_means(values: np.ndarray, window: int) -> np.ndarray:
    """Means of consecutive non-overlapping windows (NaN rows, updates before any episode ended,
    ignored); a last partial window is dropped."""
    n = len(values) // window
    blocks = np.asarray(values[: n * window], dtype=np.float64).reshape(n, window)
    with np.errstate(all="ignore"):
        return np.array([np.nanmean(b) if np.isfinite(b).any() else np.nan for b in blocks])


def plateau(log: RunLog, key: str = "reward", window: int = 50, tolerance: float = 0.05) -> dict:
    """The plateau test of the module docstring on column ``key`` of the training log."""
    if window < 1 or not 0.0 <= tolerance <= 1.0:
        raise ValueError("window must be at least 1 and tolerance within [0, 1]")
    if key not in log.train:
        raise RunLogError(f"{log.name}: train.csv has no column '{key}' (has: {', '.join(sorted(log.train))})")
    means = window_means(log.train[key], window)
    out: dict = {
        "key": key,
        "window": window,
        "tolerance": tolerance,
        "window_means": [round(float(m), 4) for m in means],
    }
    if len(means) < 3:
        return {**out, "reached": False, "why": f"fewer than 3 windows of {window} updates"}
    gain = float(means.max() - means[0])
    last_gain = float(means[-1] - means[-2])
    out |= {"gain": round(gain, 4), "last_window_gain": round(last_gain, 4)}
    if gain <= 0.0:
        return {**out, "reached": False, "why": "no gain over the first window: the run has not learned"}
    share = last_gain / gain
    reached = share <= tolerance
    why = f"the last window gained {100 * share:.0f} % of the total gain (at most {100 * tolerance:.0f} % is a plateau)"
    # where the plateau began: the first window within tolerance * gain of the final level (the mean
    # of the last two windows)
    start = None
    if reached:
        level = float(means[-2:].mean())
        start = int(np.flatnonzero(means >= level - tolerance * gain)[0])
    update = log.train["update"]
    return {
        **out,
        "last_window_share": round(share, 4),
        "reached": bool(reached),
        "why": why,
        "plateau_from_update": int(update[start * window]) if start is not None else None,
        "plateau_from_elapsed_s": (
            round(float(log.train["elapsed_s"][start * window]), 1)
            if start is not None and "elapsed_s" in log.train
            else None
        ),
    }


def summary(log: RunLog, window: int = 50, tolerance: float = 0.05, key: str = "reward") -> dict:
    """What a reader of a run wants first: its length, its end, its plateau, its validations."""
    t = log.train
    last = {k: float(t[k][-1]) for k in ("update", "decisions", "elapsed_s") if k in t}
    tail = {k: round(float(np.nanmean(t[k][-window:])), 4) for k in ("reward", "sr", "spl", "entropy") if k in t}
    val = [
        {k: round(float(log.val[k][i]), 4) for k in ("update", "sr", "spl", "distance_to_goal") if k in log.val}
        for i in range(len(log.val.get("update", [])))
    ]
    return {
        "run": log.name,
        "updates": int(last.get("update", 0)),
        "decisions": int(last.get("decisions", 0)),
        "minutes": round(last.get("elapsed_s", 0.0) / 60.0, 1),
        f"last_{window}_updates": tail,
        "plateau": plateau(log, key, window, tolerance),
        "validation": val,
    }


X_AXES = {"decisions": ("decisions", 1.0), "updates": ("update", 1.0), "minutes": ("elapsed_s", 1.0 / 60.0)}


def _x(columns: dict[str, np.ndarray], axis: str) -> np.ndarray:
    key, scale = X_AXES[axis]
    if key not in columns:
        raise RunLogError(f"the logs have no column '{key}' for an x axis of {axis}")
    return columns[key] * scale


def draw(logs: Sequence[RunLog], out: str | Path, window: int = 50, x_axis: str = "decisions") -> Path:
    """A 2 x 2 figure against ``x_axis`` (decisions, updates or minutes): training reward, training
    SR / SPL, validation SR / SPL, validation distance to goal; one colour per run."""
    if x_axis not in X_AXES:
        raise ValueError(f"x_axis must be one of {', '.join(X_AXES)}, not {x_axis!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    (ax_r, ax_s), (ax_v, ax_d) = axes
    lows: list[float] = []
    highs: list[float] = []
    for i, log in enumerate(logs):
        colour = f"C{i}"
        t = log.train
        x = _x(t, x_axis)
        ax_r.plot(x, t["reward"], color=colour, alpha=0.25, linewidth=0.7)
        finite = t["reward"][np.isfinite(t["reward"])]
        if len(finite):  # the first updates' few, very long episodes would squash the rest of the curve
            lows.append(float(np.percentile(finite, 2)))
            highs.append(float(finite.max()))
        means = window_means(t["reward"], window)
        if len(means):
            centres = window_means(x, window)
            ax_r.plot(centres, means, "o-", color=colour, label=log.name)
        for key, style in (("sr", "-"), ("spl", "--")):
            if key in t:
                ax_s.plot(x, t[key], style, color=colour, label=f"{log.name} {key.upper()}")
        v = log.val
        if "update" in v and len(v["update"]):
            xv = _x(v, x_axis)
            ax_v.plot(xv, v["sr"], "o-", color=colour, label=f"{log.name} SR")
            ax_v.plot(xv, v["spl"], "s--", color=colour, label=f"{log.name} SPL")
            ax_d.plot(xv, v["distance_to_goal"], "o-", color=colour, label=log.name)
    if lows:
        pad = 0.05 * (max(highs) - min(lows) or 1.0)
        ax_r.set_ylim(min(lows) - pad, max(highs) + pad)
    xlabel = {"decisions": "decisions", "updates": "PPO updates", "minutes": "wall time [min]"}[x_axis]
    for ax, title in (
        (ax_r, f"training reward per episode (dots: means of {window} updates)"),
        (ax_s, "training SR and SPL (recent episodes)"),
        (ax_v, "validation on val_unheard: SR and SPL"),
        (ax_d, "validation on val_unheard: distance to goal [m]"),
    ):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
