"""The smoke test's checks fail on a trainer that cannot learn (``smoke.py``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from smoke import REWARD_GAIN, learning_margins, make_easy_episodes, smoke_config, train


@pytest.fixture(scope="module")
def easy_episodes():
    return make_easy_episodes()


def test_smoke_checks_fail_when_nothing_is_learned(easy_episodes, tmp_path: Path) -> None:
    """The same checks on a trainer that cannot learn (learning rate 0): neither margin is met,
    so the smoke test fails on a broken trainer instead of passing by luck."""
    library, episodes = easy_episodes
    short = [replace(e, max_steps=100) for e in episodes]  # a frozen policy walks to the step limit: keep it short
    run = train(smoke_config(lr=0.0, steps=8), tmp_path / "frozen", short, updates=20)
    gain, closer = learning_margins(run, short, library, repeats=2)  # equal weights: any number of episodes shows it
    assert closer == 0.0  # the very same weights: the same sampled episodes
    assert gain < REWARD_GAIN, gain
