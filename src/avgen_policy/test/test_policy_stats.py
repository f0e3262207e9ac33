"""The results-table cell: one "mean [lo, hi]" formatter for every table (evaluate, model cards, stack)."""

from __future__ import annotations

from avgen_policy.stats import format_interval, summarise


def test_format_interval_scales_and_rounds_each_number():
    m = {"mean": 0.1125, "ci95": [0.0941, 0.13349]}
    assert format_interval(m, 100.0) == "11.2 [9.4, 13.3]"
    assert format_interval(m, 1.0, 3) == "0.113 [0.094, 0.133]"
    assert format_interval({"mean": 4.7251, "ci95": (4.4349, 5.0251)}, 1.0, 2) == "4.73 [4.43, 5.03]"
    assert format_interval({"mean": 0.0, "ci95": [0.0, 0.0038]}, 100.0) == "0.0 [0.0, 0.4]"


def test_format_interval_reads_a_summary():
    rows = [
        {"success": s, "spl": s, "sna": s, "soft_spl": s, "distance_to_goal": 1.0, "num_actions": 10} for s in (1, 0)
    ]
    summary = summarise(rows)
    assert format_interval(summary["sr"], 100.0) == "50.0 [9.5, 90.5]"  # Wilson, n = 2
    assert format_interval(summary["distance_to_goal"], 1.0, 2) == "1.00 [1.00, 1.00]"


def _row(scene: str, sound: str, success: int) -> dict:
    return {"scene_id": scene, "sound_id": sound, "success": success, "spl": 0.5 * success, "sna": 0.0,
            "soft_spl": 0.0, "distance_to_goal": 1.0 - success, "num_actions": 20}  # fmt: skip


def test_breakdown_groups_by_family_hardest_first():
    """evaluate --by: one row per sound family (variants pooled), the lowest SR first; a recorded
    sound (--sounds) is its own family; the groups hold every episode once."""
    from avgen_policy.evaluation import breakdown, markdown_breakdown

    rows = [_row("h0", "piano_1", 0), _row("h1", "piano_3", 1), _row("h0", "dog_bark_2", 1), _row("h1", "bell", 0)]
    groups = breakdown(rows, "family")
    assert [g["group"] for g in groups] == ["bell", "piano", "dog_bark"]
    assert [g["episodes"] for g in groups] == [1, 2, 1]
    assert groups[1]["sr"]["mean"] == 0.5 and groups[1]["spl"]["mean"] == 0.25
    assert [g["group"] for g in breakdown(rows, "scene")] == ["h0", "h1"]  # equal SR and SPL: by name
    assert len(breakdown(rows, "sound")) == 4
    table = markdown_breakdown(groups, "family")
    assert table.splitlines()[0] == "| family | episodes | SR % | SPL % |"
    assert "| piano | 2 | 50.0 [9.5, 90.5] |" in table


def test_breakdown_refuses_an_unknown_grouping():
    import pytest

    from avgen_policy.evaluation import breakdown

    for rows in ([_row("h0", "piano_1", 1)], []):
        with pytest.raises(ValueError, match="family"):
            breakdown(rows, "room")


def test_outcomes_tell_wrong_stops_from_the_step_limit_and_count_near_misses():
    """evaluate's outcomes line: a failure whose actions end in STOP (0) is a wrong STOP, any
    other failure ran into the step limit; near misses end within 1 m of the goal; the episodes
    that stood on the goal node without stopping there are counted (rows of older files, without
    the flag, give no count)."""
    import pytest

    from avgen_policy.evaluation import outcome_of, outcomes, outcomes_line

    def ended(success: int, actions: str, distance: float, reached: bool) -> dict:
        return {"success": success, "actions": actions, "distance_to_goal": distance, "reached_goal": reached}

    rows = [
        ended(1, "1110", 0.0, True),
        ended(0, "110", 1.0, False),  # one node short
        ended(0, "1210", 3.0, True),  # passed over the sound, stopped later elsewhere
        ended(0, "1212", 0.0, True),  # stood on the goal, never stopped
        ended(0, "3131", 2.0, True),
        ended(0, "1111", 7.0, False),
    ]
    assert [outcome_of(r) for r in rows[:3]] == ["success", "wrong_stop", "wrong_stop"]
    o = outcomes(rows)
    assert o["success"] == {"episodes": 1}
    assert o["wrong_stop"] == {"episodes": 2, "distance_median": 2.0, "near_misses": 1, "reached_goal": 1}
    assert o["max_steps"] == {"episodes": 3, "distance_median": 2.0, "near_misses": 1, "reached_goal": 2}
    assert outcomes_line(o) == (
        "outcomes: 1 found; 2 wrong STOPs (median 2.0 m from the goal, 1 within 1 m, 1 stood on it); "
        "3 at the step limit (median 2.0 m from the goal, 1 within 1 m, 2 stood on it)"
    )
    assert outcomes_line(outcomes(rows[:1])) == "outcomes: 1 found; 0 wrong STOPs; 0 at the step limit"
    old = [{k: v for k, v in r.items() if k != "reached_goal"} for r in rows]
    assert outcomes(old)["max_steps"]["reached_goal"] is None
    assert "within 1 m)" in outcomes_line(outcomes(old))
    with pytest.raises(ValueError, match="no 'actions'"):
        outcomes([{"episode_id": "x/1", "success": 0, "distance_to_goal": 2.0}])


def test_reached_goal_is_what_a_replay_of_the_actions_on_the_graph_shows():
    """Each row's ``reached_goal`` (from the env's node trajectory and the slot's goal) equals
    whether replaying its low-level actions from the start pose on the navigation graph ever
    stands on the goal node: the oracle's rows do, the random agent's here do not."""
    from dataclasses import replace

    import numpy as np

    from avgen_policy.evaluation import evaluate
    from avgen_sim.episodes import load_split, resolve
    from avgen_sim.world import SceneLibrary

    episodes = [replace(ep, max_steps=120) for ep in load_split("val_unheard")[:2]]  # short random walks
    library = SceneLibrary()
    flags = {}
    for agent in ("oracle", "random"):
        rows, _, _ = evaluate(agent, episodes, num_envs=2, library=library, progress=False)
        for ep, row in zip(episodes, rows, strict=True):
            res = resolve(ep, library)
            graph = res.entry.graph
            node, heading, visited = np.array(res.start_node), np.array(ep.start_heading), False
            for a in row["actions"]:
                node, heading, _ = graph.step(node, heading, np.array(int(a)))
                visited |= int(node) == res.goal_node
            assert row["reached_goal"] == visited, (agent, ep.episode_id)
            flags.setdefault(agent, []).append(row["reached_goal"])
    assert flags == {"oracle": [True, True], "random": [False, False]}
