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
