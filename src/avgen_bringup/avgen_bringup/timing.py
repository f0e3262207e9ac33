"""Latencies of the step loop from message arrival times, ROS-free.

Every message of the loop carries the stamp of the observation it answers (DESIGN.md section 2),
so one observer that records when each (topic, stamp) first arrived can time every stage: the
latency of a stage A -> B at step t is ``arrival[B][t] - arrival[A][t]``. Re-publications of a
step (a lost message, a retry) keep the first arrival, so they show up as latency, not hide it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

OBSERVATION = ("/avgen/audio", "/camera/depth/image_raw", "/odom")
"""The topics that make up the observation of a step; it is complete when the last arrives."""

STAGES: dict[str, tuple[tuple[str, ...], str]] = {
    "observation_to_occupancy": (("/camera/depth/image_raw", "/odom"), "/avgen/occupancy"),
    "observation_to_acoustic_map": (("/avgen/audio", "/odom"), "/avgen/acoustic_map"),
    "maps_to_decision_request": (("/avgen/occupancy", "/avgen/acoustic_map"), "/avgen/decision_request"),
    "decision_request_to_waypoint": (("/avgen/decision_request",), "/avgen/waypoint"),
    "waypoint_to_action": (("/avgen/waypoint",), "/avgen/action"),
    "maps_to_action": (("/avgen/occupancy", "/avgen/acoustic_map"), "/avgen/action"),
    "observation_to_action": (OBSERVATION, "/avgen/action"),
    "action_to_next_observation": (("/avgen/action",), "next:" + "/avgen/audio"),
}
"""Stage name -> (the inputs, of which the last to arrive starts the stage; the output)."""


def _summary(values: Iterable[float]) -> dict:
    v = np.asarray(list(values), dtype=np.float64) * 1000.0
    if v.size == 0:
        return {"count": 0}
    return {
        "count": int(v.size),
        "mean_ms": round(float(v.mean()), 3),
        "p50_ms": round(float(np.percentile(v, 50)), 3),
        "p99_ms": round(float(np.percentile(v, 99)), 3),
        "max_ms": round(float(v.max()), 3),
    }


def stage_latencies(arrivals: Mapping[str, Mapping[float, float]], step: float = 1.0) -> dict[str, dict]:
    """Per stage: count, mean, p50, p99 and max in milliseconds over the steps where both ends
    were seen. ``arrivals[topic][stamp]`` is the first arrival time [s] of that step's message;
    ``next:<topic>`` means the message of the following step (stamp + ``step``)."""
    out = {}
    for name, (inputs, output) in STAGES.items():
        shift = 0.0
        if output.startswith("next:"):
            output, shift = output[5:], step
        ends = arrivals.get(output, {})
        values = []
        for t, t_out in _stamps(ends, shift):
            starts = [arrivals.get(topic, {}).get(t) for topic in inputs]
            if any(s is None for s in starts):
                continue
            values.append(t_out - max(starts))
        out[name] = _summary(values)
    return out


def _stamps(ends: Mapping[float, float], shift: float):
    for t_out_stamp, t_out in ends.items():
        yield round(t_out_stamp - shift, 6), t_out


def steps_per_second(observations: Mapping[float, float], step: float = 1.0) -> float:
    """Steady-state low-level steps per wall second: over every pair of consecutive steps (stamps
    ``t`` and ``t + step``, so episode resets are left out), steps / the time between them."""
    gaps = [observations[round(t + step, 6)] - a for t, a in observations.items() if round(t + step, 6) in observations]
    total = float(sum(gaps))
    return len(gaps) / total if gaps and total > 0 else 0.0
