"""Evaluating agents on fixed episodes: learned checkpoints, and the reference agents every
table needs: random actions; ``oracle``, following the true shortest path action by action; and
``waypoint_oracle``, AV-WaN's pipeline (maps, navigability mask, planner) driven by the geodesic
waypoint oracle (:meth:`WaypointEnv.oracle_targets`), the ceiling of a waypoint policy; and
``goal_greedy``, the same pipeline walking to the waypoint nearest the true goal in a straight
line (the ceiling of an agent that localises the sound and then walks toward it).

AV-WaN and AV-GeN take the argmax over the masked waypoints, or sample at their model's low
``model.act_temperature`` (:func:`avgen_policy.agent.acting`); AV-NAV samples, as SoundSpaces
evaluates. Episodes run in parallel environments; an environment that finishes takes
the next episode, so results do not depend on the number of environments.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from avgen_policy.agent import Agent, acting
from avgen_policy.builders import build_env, build_library
from avgen_policy.checkpoint import CheckpointError, load_policy
from avgen_policy.config import AgentConfig
from avgen_policy.stats import format_interval, summarise
from avgen_sim.env import BatchedNavEnv, EnvConfig
from avgen_sim.episodes import Episode
from avgen_sim.sounds import SoundBank, family_of
from avgen_sim.world import SceneLibrary

REFERENCE_AGENTS = ("random", "oracle", "waypoint_oracle", "goal_greedy")
BREAKDOWNS = ("family", "sound", "scene")  # what ``breakdown`` groups episodes by
# How an episode ends (``outcome_of``), in the words of the stack's EpisodeStatus reasons.
OUTCOMES = ("success", "wrong_stop", "max_steps")
NEAR_MISS_M = 1.0  # a failure this close to the goal (one node of the 1 m grid) is a near miss


def _row(ep: Episode, metrics: dict, decisions: int, actions: Sequence[int] = ()) -> dict:
    """One episode's result; ``actions`` is the low-level action sequence as digits (0 STOP,
    1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT), enough to replay the episode exactly."""
    return {
        "episode_id": ep.episode_id,
        "scene_id": ep.scene_id,
        "sound_id": ep.sound_id,
        **metrics,
        "decisions": int(decisions),
        "actions": "".join(str(int(a)) for a in actions),
    }


def _run_reference(
    kind: str, episodes: Sequence[Episode], library: SceneLibrary, num_envs: int, seed: int, progress: bool
) -> tuple[list[dict], dict]:
    env = BatchedNavEnv(library, episodes, min(num_envs, len(episodes)), EnvConfig(observations=()), autoreset=False)
    rng = np.random.default_rng(seed)

    def choose(_obs, _active):
        return env.oracle_actions_now() if kind == "oracle" else rng.integers(0, 4, env.num_envs)

    def step(actions, active):
        _, _, term, trunc, info = env.step(actions, active)
        return term | trunc, info

    return _loop(env, episodes, choose, progress, lambda e, ep: env.reset_env(e, ep), step, kind)


def _loop(
    env,
    episodes,
    choose: Callable,
    progress: bool,
    reset_one: Callable,
    step: Callable,
    label: str,
    on_start: Callable | None = None,
):
    """Run ``episodes`` on ``env``'s E parallel slots. ``choose(obs, active)`` gives actions,
    ``step(actions, active)`` returns (..., info) with ``metrics`` of finished episodes."""
    E = env.num_envs
    queue = list(range(len(episodes)))
    slot_episode = [-1] * E
    core = getattr(env, "core", env)  # a WaypointEnv's BatchedNavEnv, or the core itself
    slot_goal = [-1] * E  # the goal node of each slot's episode, read when it starts
    decisions = np.zeros(E, dtype=np.int64)
    rows: dict[int, dict] = {}
    trajectories: dict[str, list[int]] = {}
    active = np.zeros(E, dtype=bool)
    for e in range(E):
        if queue:
            i = queue.pop(0)
            reset_one(e, episodes[i])
            slot_episode[e], active[e] = i, True
            slot_goal[e] = core.resolved[e].goal_node
            if on_start:
                on_start(e)
    obs = None
    bar = tqdm(total=len(episodes), desc=f"evaluate {label}", disable=not progress, unit="ep", leave=False)
    while active.any():
        actions = choose(obs, active)
        out = step(np.where(active, actions, 0), active)
        info = out[-1]
        obs = out[0] if len(out) == 3 and isinstance(out[0], dict) else None
        decisions += active
        finished = [e for e in range(E) if active[e] and e in info.get("metrics", {})]
        for e in finished:
            ep = episodes[slot_episode[e]]
            row = _row(ep, info["metrics"][e], decisions[e], info.get("actions", {}).get(e, ()))
            trajectories[ep.episode_id] = list(info["trajectory"][e])
            row["reached_goal"] = slot_goal[e] in trajectories[ep.episode_id]  # stood on it, stopped or not
            rows[slot_episode[e]] = row
            decisions[e] = 0
            bar.update(1)
            if queue:
                i = queue.pop(0)
                reset_one(e, episodes[i])
                slot_episode[e] = i
                slot_goal[e] = core.resolved[e].goal_node
                if on_start:
                    on_start(e)
            else:
                active[e] = False
    bar.close()
    return [rows[i] for i in range(len(episodes))], trajectories


def _run_waypoint_reference(env, episodes: list[Episode], progress: bool, kind: str):
    """``waypoint_oracle`` (the waypoints geodesically nearest the goal) or ``goal_greedy`` (the
    waypoint nearest the true goal in a straight line) through the agent's own maps and planner."""
    fresh = set()  # envs whose navigability masks are not yet computed (a step computes them)

    def reset_one(e: int, ep: Episode) -> None:
        env.reset_one(e, ep)
        fresh.add(e)

    def choose(_obs, _active):
        if fresh:
            env.observe()
            fresh.clear()
        return env.oracle_waypoints() if kind == "waypoint_oracle" else env.goal_greedy_waypoints()

    def step(actions, active):
        _, _, done, info = env.step(actions, active)
        return done, info

    return _loop(env, episodes, choose, progress, reset_one, step, kind)


def evaluate(
    spec: str,
    episodes: Sequence[Episode],
    num_envs: int = 8,
    library: SceneLibrary | None = None,
    bank: SoundBank | None = None,
    seed: int = 0,
    progress: bool = True,
    config: AgentConfig | None = None,
    policy=None,
    device: str = "cpu",
    goal_greedy: bool = False,
    forget_at: Sequence[int] = (),
    temperature: float | None = None,
    stop_offset: float | None = None,
) -> tuple[list[dict], dict, str]:
    """Per-episode rows, trajectories (node ids per episode) and the agent kind of ``spec``:
    a checkpoint file, a shipped model name, ``random`` or ``oracle``. A loaded checkpoint's
    network runs on ``device`` (a given ``policy`` stays where it is). ``goal_greedy``: a waypoint
    agent with a goal head walks toward where its head says the sound is
    (:meth:`WaypointEnv.goal_greedy_waypoints`) instead of following its actor: how well the
    network localises the sound, apart from how it chooses. ``forget_at``: decisions (counted
    from 0 over the run, one env) before which the agent's memory is cleared, as it is for a
    policy_node restarted mid-episode: what the policy does from that state (the fault tests).
    ``temperature``: how a waypoint agent picks its waypoints, instead of its model's
    ``act_temperature`` (0: the argmax); ``stop_offset``: added to STOP's logit, instead of its
    ``act_stop_offset``."""
    if not episodes:
        raise ValueError("no episodes to evaluate")
    if spec in ("random", "oracle"):
        library = library or SceneLibrary()
        rows, traj = _run_reference(spec, episodes, library, num_envs, seed, progress)
        return rows, traj, spec
    if spec in ("waypoint_oracle", "goal_greedy"):
        from avgen_policy.config import load_config  # the cpu preset's maps and planner; no network

        config = config or load_config("av_wan", "cpu")
    elif policy is None:
        policy, config, _ = load_policy(spec, device=device)
    library = library or build_library(config)
    n = min(num_envs, len(episodes))
    env = build_env(config, library, list(episodes), n, seed=seed, training=False, bank=bank, autoreset=False)
    if policy is None:
        return (*_run_waypoint_reference(env, list(episodes), progress, spec), spec)
    if goal_greedy and (config.agent == "av_nav" or getattr(policy, "goal", None) is None):
        raise CheckpointError(
            f"{spec}: goal-greedy evaluation needs a waypoint agent with a goal head (model.goal_head)"
        )
    agent = Agent(policy, n, seed=seed, **acting(config, temperature, stop_offset))
    state = {"obs": None, "decisions": 0}
    if forget_at and n != 1:
        raise ValueError("forget_at needs num_envs=1")

    def reset_one(e: int, ep: Episode) -> None:
        env.reset_one(e, ep)
        state["obs"] = None

    def started(e: int) -> None:
        m = agent.masks.clone()
        m[e] = 0.0
        agent.masks = m

    def choose(_obs, active):
        if state["obs"] is None:
            state["obs"] = env.observe()
        if state["decisions"] in forget_at:
            agent.masks = torch.zeros_like(agent.masks)
        state["decisions"] += 1
        actions, _, _ = agent.act(state["obs"])
        if goal_greedy:
            with torch.no_grad():
                predicted = policy.goal(agent.state[0]).cpu().numpy()
            return env.goal_greedy_waypoints(predicted)
        return actions

    def step(actions, active):
        obs, _, done, info = env.step(actions, active)
        state["obs"] = obs
        return obs, done, info

    rows, traj = _loop(env, list(episodes), choose, progress, reset_one, step, config.agent, started)
    return rows, traj, config.agent


def report(rows: list[dict], agent: str, split: str) -> dict:
    return {"agent": agent, "split": split, **summarise(rows), "rows": rows}


def markdown_table(results: list[dict]) -> str:
    """One row per result: SR, SPL, SNA, distance to goal, each with its 95 % interval."""
    lines = [
        "| agent | split | episodes | SR % | SPL % | SNA % | distance to goal m |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        pct = " | ".join(format_interval(r[key], 100.0) for key in ("sr", "spl", "sna"))
        metres = format_interval(r["distance_to_goal"], 1.0, 2)
        lines.append(f"| {r['agent']} | {r['split']} | {r['episodes']} | {pct} | {metres} |")
    return "\n".join(lines)


def group_of(row: dict, by: str) -> str:
    """The group of one episode's row: its sound's family (a recorded sound of ``--sounds`` is its
    own family), its sound, or its scene."""
    if by == "scene":
        return row["scene_id"]
    if by == "sound":
        return row["sound_id"]
    if by == "family":
        return family_of(row["sound_id"])
    raise ValueError(f"breakdown by one of {BREAKDOWNS}, not {by!r}")


def breakdown(rows: list[dict], by: str) -> list[dict]:
    """SR and SPL per group of episodes (:func:`group_of`), hardest group first: where an agent
    fails, e.g. which sound families make a heard split harder than an unheard one."""
    if by not in BREAKDOWNS:
        raise ValueError(f"breakdown by one of {BREAKDOWNS}, not {by!r}")
    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(group_of(row, by), []).append(row)
    out = [{"group": name, **summarise(members)} for name, members in groups.items()]
    return sorted(out, key=lambda g: (g["sr"]["mean"], g["spl"]["mean"], g["group"]))


def outcome_of(row: dict) -> str:
    """How one episode ended: found, a STOP elsewhere (``wrong_stop``), or the step limit
    (``max_steps``). The low-level actions (``_row``) end in a STOP (0) exactly when the agent
    stopped: a STOP on the last step ends the episode before the limit does."""
    if row["success"]:
        return "success"
    if "actions" not in row:
        raise ValueError(f"episode {row.get('episode_id', '?')}: no 'actions' (rows of evaluate --json have them)")
    return "wrong_stop" if row["actions"].endswith("0") else "max_steps"


def outcomes(rows: list[dict]) -> dict:
    """Episodes per outcome; for the two failures also the median distance to the goal at the end,
    the near misses (at most NEAR_MISS_M away) and the episodes that stood on the goal node at
    some step without stopping there: where a better STOP, not a better search, was missing."""
    out: dict[str, dict] = {}
    for name in OUTCOMES:
        ended = [r["distance_to_goal"] for r in rows if outcome_of(r) == name]
        entry: dict = {"episodes": len(ended)}
        if name != "success":
            entry["distance_median"] = float(np.median(ended)) if ended else None
            entry["near_misses"] = sum(d <= NEAR_MISS_M + 1e-9 for d in ended)
            reached = [r.get("reached_goal") for r in rows if outcome_of(r) == name]
            # rows of older JSON files lack the flag: no count rather than a wrong one
            entry["reached_goal"] = sum(map(bool, reached)) if None not in reached else None
        out[name] = entry
    return out


def outcomes_line(o: dict) -> str:
    """The outcomes in one line under the results table."""

    def failure(name: str, label: str) -> str:
        f = o[name]
        if not f["episodes"]:
            return f"0 {label}"
        passed = "" if f.get("reached_goal") is None else f", {f['reached_goal']} stood on it"
        return (
            f"{f['episodes']} {label} (median {f['distance_median']:.1f} m from the goal, "
            f"{f['near_misses']} within {NEAR_MISS_M:g} m{passed})"
        )

    return (
        f"outcomes: {o['success']['episodes']} found; {failure('wrong_stop', 'wrong STOPs')}; "
        f"{failure('max_steps', 'at the step limit')}"
    )


def markdown_breakdown(groups: list[dict], by: str) -> str:
    """One row per group of :func:`breakdown`: episodes, SR and SPL with their 95 % intervals."""
    lines = [f"| {by} | episodes | SR % | SPL % |", "|---|---|---|---|"]
    for g in groups:
        sr, spl = format_interval(g["sr"], 100.0), format_interval(g["spl"], 100.0)
        lines.append(f"| {g['group']} | {g['episodes']} | {sr} | {spl} |")
    return "\n".join(lines)


def draw_trajectories(
    episodes: Sequence[Episode],
    trajectories: dict,
    library: SceneLibrary,
    out_dir: Path,
    which: Sequence[str],
    agent: str,
) -> list[Path]:
    """Top-down pictures (thesis figures 4.2-4.4): shortest path in green, the agent in blue."""
    from avgen_sim.topdown import draw_episode

    out_dir.mkdir(parents=True, exist_ok=True)
    by_id = {e.episode_id: e for e in episodes}
    paths = []
    for eid in which:
        ep = by_id[eid]
        out = out_dir / f"{agent}-{eid.replace('/', '_')}.png"
        title = f"{agent}: {eid} ({ep.scene_id}, sound {ep.sound_id})"
        draw_episode(ep, library, out, title, trajectory=trajectories.get(eid))
        paths.append(out)
    return paths


def with_sounds(episodes: Sequence[Episode], sound_ids: Sequence[str]) -> list[Episode]:
    """The same episodes with the sounds of a folder instead, assigned round-robin."""
    return [replace(e, sound_id=sound_ids[i % len(sound_ids)]) for i, e in enumerate(episodes)]
