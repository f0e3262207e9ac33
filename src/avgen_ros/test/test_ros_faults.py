"""The AVGEN_FAULTS test hook's spec and choices (ROS-free)."""

from __future__ import annotations

import pytest

from avgen_ros import faults


def test_a_spec_gives_the_shares_and_its_choices_are_seeded_per_node() -> None:
    spec = faults.parse("drop:0.1, dup:0.05,delay:0.2,delay_ms:30,seed:4")
    assert (spec.drop, spec.dup, spec.delay, spec.delay_ms, spec.seed) == (0.1, 0.05, 0.2, 30.0, 4)
    a = [spec.seeded("sim_node").fate() for _ in range(1)] + [spec.fate() for _ in range(9999)]
    counts = spec.counts
    assert sum(counts.values()) == 10_000
    assert 800 < counts[faults.DROP] < 1200 and 350 < counts[faults.DUPLICATE] < 650
    assert 1700 < counts[faults.DELAY] < 2300
    again = faults.parse("drop:0.1,dup:0.05,delay:0.2,seed:4").seeded("sim_node")
    assert [again.fate() for _ in range(10_000)] == a
    other = faults.parse("drop:0.1,dup:0.05,delay:0.2,seed:4").seeded("policy_node")
    assert [other.fate() for _ in range(100)] != a[:100]
    assert "10000 messages: " in spec.summary()


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("drop=0.1", "KEY:VALUE"),
        ("lose:0.1", "KEY:VALUE"),
        ("drop:lots", "not a number"),
        ("drop:0.7,dup:0.5", "summing to at most 1"),
        ("delay:-0.1", "shares in 0..1"),
        ("delay_ms:1e9", "delay_ms"),
    ],
)
def test_a_bad_spec_is_refused_with_the_reason(text: str, needle: str) -> None:
    with pytest.raises(faults.FaultSpecError, match=needle):
        faults.parse(text)


def test_unset_or_empty_injects_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(faults.ENV, raising=False)
    assert faults.from_environment("n") is None
    monkeypatch.setenv(faults.ENV, "delay_ms:20")
    assert faults.from_environment("n") is None
    monkeypatch.setenv(faults.ENV, "dup:0.5")
    assert faults.from_environment("n").dup == 0.5
