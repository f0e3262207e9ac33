"""Where the time of a training update goes: wall time per stage, gathered by wrapping the bound
methods of a live trainer (the benchmark's breakdown; nothing in the hot path knows of it).

Times are exclusive: a stage's time excludes the stages called inside it (the waypoint env's
``step`` holds the planner, the simulator, both maps; the simulator's step holds the depth
renders), so the stages and ``other`` (what no stage covers: the trainer's loop, rollout storage)
add up to the wall time measured. A wrapper costs about 0.6 us a call; a waypoint decision makes
about 40 timed calls in 15-30 ms, so the breakdown adds about 0.1 %.
"""

from __future__ import annotations

import functools
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from typing import Any

# (path from the trainer, method, stage); ``[*]`` means every element of a list
_COMMON: tuple[tuple[str, str, str], ...] = (
    ("agent", "act", "policy_act"),
    ("ppo", "update", "ppo_update"),
    ("env.core", "step", "simulator"),
    ("env.core", "reset_env", "episode_reset"),
    ("env.core", "depth", "depth"),
    ("env.audio", "render_features", "spectrogram"),
    ("env.audio", "alternative_spectrogram", "afso_alternative"),
)
WAYPOINT_STAGES: tuple[tuple[str, str, str], ...] = (
    *_COMMON,
    ("env", "step", "waypoint_env"),
    ("env", "observe", "observation_maps"),
    ("env.audio", "heard_intensity", "acoustic_intensity"),
    ("env.maps[*]", "update", "occupancy"),
    ("env.maps[*]", "reset", "occupancy"),
    ("env.acoustic[*]", "write", "acoustic_map"),
    ("env.planners[*]", "step", "planner"),
    ("env.planners[*]", "set_waypoint", "planner"),
    ("env.planners[*]", "navigable_lattice", "planner"),
)
LOW_LEVEL_STAGES: tuple[tuple[str, str, str], ...] = (*_COMMON, ("env", "step", "low_level_env"))


def stages_for(env: Any) -> tuple[tuple[str, str, str], ...]:
    """The stage table of a training env: waypoints (AV-WaN, AV-GeN) or low-level actions (AV-NAV)."""
    from avgen_policy.waypoint_env import WaypointEnv

    return WAYPOINT_STAGES if isinstance(env, WaypointEnv) else LOW_LEVEL_STAGES


def _targets(root: Any, path: str) -> list[Any]:
    objs = [root]
    for part in path.split("."):
        many = part.endswith("[*]")
        name = part.removesuffix("[*]")
        objs = [getattr(o, name) for o in objs]
        if many:
            objs = [x for o in objs for x in o]
    return objs


class StageClock:
    """Exclusive wall time and call counts per stage; ``wrap`` times one method of one object."""

    def __init__(self) -> None:
        self.seconds: defaultdict[str, float] = defaultdict(float)
        self.calls: Counter[str] = Counter()
        self._children: list[float] = []  # time spent in timed calls below each open one
        self._wrapped: list[tuple[Any, str]] = []
        self.low_steps = 0  # low-level steps of the env steps timed (info["low_steps"])

    def wrap(self, obj: Any, method: str, stage: str, on_result: Callable[[Any], None] | None = None) -> None:
        fn = getattr(obj, method)
        clock = self

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            clock._children.append(0.0)
            t0 = time.perf_counter()
            try:
                result = fn(*args, **kwargs)
            finally:
                total = time.perf_counter() - t0
                inner = clock._children.pop()
                clock.seconds[stage] += total - inner
                clock.calls[stage] += 1
                if clock._children:
                    clock._children[-1] += total
            if on_result is not None:
                on_result(result)
            return result

        setattr(obj, method, timed)  # an instance attribute shadows the class's method
        self._wrapped.append((obj, method))

    def instrument(self, root: Any, stages: tuple[tuple[str, str, str], ...]) -> None:
        """Wrap every (path, method) of ``stages`` that ``root`` has (the AV-NAV env has no maps)."""
        for path, method, stage in stages:
            try:
                objs = _targets(root, path)
            except AttributeError:
                continue
            for obj in objs:
                if hasattr(obj, method):
                    counts = (path, method) == ("env", "step")
                    self.wrap(obj, method, stage, self._count_low_steps if counts else None)

    def _count_low_steps(self, result: tuple) -> None:
        self.low_steps += int(result[3]["low_steps"].sum())

    def restore(self) -> None:
        """Remove every wrapper (the objects use their classes' methods again)."""
        for obj, method in reversed(self._wrapped):
            vars(obj).pop(method, None)
        self._wrapped.clear()

    def breakdown(self, wall: float, decisions: int) -> dict[str, float]:
        """Milliseconds per decision of every stage, biggest first, and ``other`` (``wall`` minus
        the stages: what none covers)."""
        per = 1000.0 / max(decisions, 1)
        out = {k: round(v * per, 3) for k, v in sorted(self.seconds.items(), key=lambda kv: -kv[1])}
        out["other"] = round((wall - sum(self.seconds.values())) * per, 3)
        return out


__all__ = ["LOW_LEVEL_STAGES", "WAYPOINT_STAGES", "StageClock", "stages_for"]
