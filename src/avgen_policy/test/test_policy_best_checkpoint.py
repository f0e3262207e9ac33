"""Which validation makes ``best.pt``: the ranking users rely on when they ship a run."""

from __future__ import annotations

from avgen_policy.trainer import val_score


def _val(spl: float, sr: float, dist: float) -> dict:
    return {"spl": spl, "success": sr, "sna": 0.0, "distance_to_goal": dist}


def test_spl_ranks_first_then_sr_then_distance() -> None:
    assert val_score(_val(0.2, 0.1, 9.0)) > val_score(_val(0.1, 0.5, 1.0))
    assert val_score(_val(0.0, 0.02, 9.0)) > val_score(_val(0.0, 0.0, 1.0))
    # all-zero SPL and SR early in a run: a validation ending closer to the goals wins
    assert val_score(_val(0.0, 0.0, 8.3)) > val_score(_val(0.0, 0.0, 10.0))
    assert not val_score(_val(0.0, 0.0, 10.0)) > val_score(_val(0.0, 0.0, 10.0))
