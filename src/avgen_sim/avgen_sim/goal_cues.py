"""The last metre: how well what an agent hears tells the goal node from the nodes next to it.

A waypoint agent succeeds only if it STOPs on the goal node, and most failures of the trained
agents are STOPs one node short, or walks across the goal without a STOP. This measures the
information for that decision in the simulator's own rendering, with no policy involved: the
listener stands on the goal node and on the nodes 1 m and 2 m away (geodesically; up to
``nodes_per_ring`` of each, four headings each) and hears the episode's sound, looped (the
steady-state rendering the agents hear).

Two questions per cue, overall and per sound family:

- ``auc_goal_vs_1m``: one observation at the goal against one observation 1 m away, from any
  episode: how often the goal's is the larger (0.5: one observation says nothing);
- ``goal_above_1m_same_heading`` / ``goal_above_1m_4_headings``: within one episode, how often the
  goal's value exceeds a 1 m neighbour's, heard at the same heading / averaged over the four
  headings: what an agent can tell by comparing poses it has visited.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np

from avgen_sim.audio import AudioRenderer
from avgen_sim.episodes import Episode, resolve
from avgen_sim.features import interaural_coherence, spectrogram
from avgen_sim.sounds import family_of
from avgen_sim.world import SceneLibrary

HEADINGS = (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi)
RINGS = (0, 1, 2)  # geodesic metres from the goal node (the navigation grid is 1 m)
CUES = ("spectrogram_mean", "intensity", "log_rms", "coherence", "drr_db")


def _cues(renderer: AudioRenderer, resolved, xy: np.ndarray, yaw: float) -> dict[str, float]:
    """The cues of one pose of env 0: the observed spectrogram's mean, the acoustic map's
    intensity, the audio's log RMS, the interaural coherence magnitude (mean over bins) and the
    BRIR's direct-to-reverberant ratio."""
    audio = renderer.heard(0, xy, yaw, 0)
    coh = interaural_coherence(audio)
    brir = renderer.brir(resolved.entry, np.asarray(resolved.episode.goal, dtype=np.float64), xy, yaw)
    return {
        "drr_db": brir.direct_to_reverberant_db(),
        "spectrogram_mean": float(spectrogram(audio).mean()),
        "intensity": float(renderer.heard_intensity(0, xy, yaw, 0)),
        "log_rms": float(np.log(np.sqrt(np.mean(np.square(audio, dtype=np.float64))) + 1e-12)),
        "coherence": float(np.hypot(coh[..., 0], coh[..., 1]).mean()),
    }


def auc(high: Sequence[float], low: Sequence[float]) -> float:
    """P(a value of ``high`` > a value of ``low``), ties counted half (the Mann-Whitney AUC)."""
    a, b = np.asarray(high, dtype=np.float64)[:, None], np.asarray(low, dtype=np.float64)[None, :]
    return float((a > b).mean() + 0.5 * (a == b).mean())


def goal_cues(
    episodes: Sequence[Episode],
    library: SceneLibrary,
    renderer: AudioRenderer | None = None,
    nodes_per_ring: int = 4,
    progress: Callable[[int], None] | None = None,
) -> dict:
    """The cues at 0, 1 and 2 m from each episode's goal and how well they tell the goal apart
    (module docstring), as a JSON-ready dict: ``overall`` and ``families``."""
    if nodes_per_ring < 1:
        raise ValueError("nodes_per_ring must be at least 1")
    renderer = renderer or AudioRenderer()
    values: dict[str, dict[str, dict[int, list[float]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    above: dict[str, dict[str, dict[str, list[float]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for i, episode in enumerate(episodes):
        resolved = resolve(episode, library)
        graph = resolved.entry.graph
        distance = graph.distances_from(resolved.goal_node)
        renderer.begin_episode(0, resolved)
        groups = ("all", family_of(episode.sound_id))
        at_goal = None
        for ring in RINGS:
            for node in np.flatnonzero(np.isclose(distance, ring))[:nodes_per_ring]:
                heard = [_cues(renderer, resolved, graph.positions[node], yaw) for yaw in HEADINGS]
                for cue in CUES:
                    for g in groups:
                        values[g][cue][ring].extend(h[cue] for h in heard)
                if ring == 0:
                    at_goal = heard
                elif ring == 1 and at_goal is not None:
                    for cue in CUES:
                        goal_v = np.array([h[cue] for h in at_goal])
                        near_v = np.array([h[cue] for h in heard])
                        for g in groups:
                            above[g][cue]["same"].append(float(np.mean(goal_v > near_v)))
                            above[g][cue]["mean"].append(float(goal_v.mean() > near_v.mean()))
        if progress:
            progress(i + 1)
    out: dict = {"episodes": len(episodes), "nodes_per_ring": nodes_per_ring, "headings": len(HEADINGS)}
    summaries = {
        g: {
            cue: {
                "mean_at_m": {str(r): round(float(np.mean(values[g][cue][r])), 4) for r in RINGS if values[g][cue][r]},
                "auc_goal_vs_1m": round(auc(values[g][cue][0], values[g][cue][1]), 3)
                if values[g][cue][0] and values[g][cue][1]
                else None,
                "goal_above_1m_same_heading": round(float(np.mean(above[g][cue]["same"])), 3)
                if above[g][cue]["same"]
                else None,
                "goal_above_1m_4_headings": round(float(np.mean(above[g][cue]["mean"])), 3)
                if above[g][cue]["mean"]
                else None,
                "neighbour_pairs": len(above[g][cue]["mean"]),
            }
            for cue in CUES
        }
        for g in values
    }
    out["overall"] = summaries.pop("all", {})
    out["families"] = dict(sorted(summaries.items()))
    return out
