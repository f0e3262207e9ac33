"""The benchmark's per-stage breakdown: exclusive times that add up to the wall time, wrappers that
change nothing the trainer computes, and a low-level step count that is the env's own."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from avgen_policy import stages
from avgen_policy.config import load_config
from avgen_policy.stages import LOW_LEVEL_STAGES, WAYPOINT_STAGES, StageClock, stages_for
from avgen_policy.trainer import Trainer


class FakeTime:
    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        return self.now


class Work:
    def __init__(self, clock: FakeTime) -> None:
        self.clock = clock

    def outer(self) -> str:
        self.clock.now += 1.0
        self.inner()
        self.clock.now += 3.0
        self.inner()
        return "done"

    def inner(self) -> None:
        self.clock.now += 2.0


def test_times_are_exclusive_and_the_rest_is_other(monkeypatch) -> None:
    fake = FakeTime()
    monkeypatch.setattr(stages, "time", fake)
    work = Work(fake)
    clock = StageClock()
    clock.wrap(work, "outer", "outer")
    clock.wrap(work, "inner", "inner")
    assert work.outer() == "done"
    assert dict(clock.seconds) == {"outer": 4.0, "inner": 4.0}
    assert dict(clock.calls) == {"outer": 1, "inner": 2}
    # 10 s of wall time for 4 decisions: 8 s in the stages, 2 s in none of them
    assert clock.breakdown(10.0, 4) == {"outer": 1000.0, "inner": 1000.0, "other": 500.0}


def test_a_raising_call_is_timed_and_the_stack_stays_balanced(monkeypatch) -> None:
    fake = FakeTime()
    monkeypatch.setattr(stages, "time", fake)

    class Boom:
        def run(self) -> None:
            fake.now += 5.0
            raise ValueError("bad input")

    boom, work = Boom(), Work(fake)
    clock = StageClock()
    clock.wrap(boom, "run", "boom")
    clock.wrap(work, "inner", "inner")
    with pytest.raises(ValueError, match="bad input"):
        boom.run()
    work.inner()
    assert dict(clock.seconds) == {"boom": 5.0, "inner": 2.0} and clock._children == []


def test_restore_gives_the_objects_their_methods_back() -> None:
    work = Work(FakeTime())
    clock = StageClock()
    clock.wrap(work, "inner", "inner")
    assert "inner" in vars(work)
    clock.restore()
    assert "inner" not in vars(work) and work.inner.__func__ is Work.inner


def _cfg(name: str):
    return load_config(
        name,
        "cpu",
        {
            "env": {"num_scenes": 2, "max_steps": 40},
            "ppo": {"num_envs": 2, "num_steps": 4, "minibatches": 1, "updates": 2},
            "model": {"hidden": 16},
            "train": {"val_every": 10**9, "checkpoint_every": 10**9, "nproc": 1},
        },
    )


def _train(name: str, out: Path, clock: StageClock | None) -> tuple[list[dict], Trainer]:
    trainer = Trainer(_cfg(name), out, progress=False)
    trainer.validate_at_end = False
    if clock is not None:
        clock.instrument(trainer, stages_for(trainer.env))
    trainer.run()
    return list(csv.DictReader((out / "train.csv").read_text().splitlines())), trainer


@pytest.mark.parametrize("name", ["av_gen", "av_nav"])
def test_an_instrumented_run_trains_the_same_and_covers_every_stage(name: str, tmp_path: Path) -> None:
    plain, _ = _train(name, tmp_path / "plain", None)
    clock = StageClock()
    timed, trainer = _train(name, tmp_path / "timed", clock)
    keep = [k for k in plain[0] if k not in ("elapsed_s", "decisions_per_s")]
    assert [{k: r[k] for k in keep} for r in timed] == [{k: r[k] for k in keep} for r in plain]

    table = WAYPOINT_STAGES if name != "av_nav" else LOW_LEVEL_STAGES
    assert stages_for(trainer.env) is table
    expected = {stage for _, _, stage in table} - {"episode_reset"}  # no episode need end in 8 decisions
    if not trainer.env.alternatives:  # AV-NAV: no AFSO, no alternative spectrograms
        expected.discard("afso_alternative")
    assert name == "av_nav" or trainer.env.alternatives
    assert expected <= set(clock.calls), expected - set(clock.calls)
    # 2 updates; while imitating, each also trains again on the rollouts kept from before it
    im = trainer.config.imitation
    replays = sum(min(u, im.replay) for u in range(2) if im.active(u))
    assert clock.calls["policy_act"] == 2 * 4 and clock.calls["ppo_update"] == 2 + replays
    assert name == "av_nav" or replays == 1  # the cpu presets of the waypoint agents imitate with replay
    decisions = 2 * 2 * 4
    if name == "av_nav":
        assert clock.low_steps == decisions  # one action per decision
    else:
        # A waypoint costs 1-10 low-level steps. The acoustic map is written at each env's first
        # pose and after every low-level step, except one that ends an episode, whose env writes the
        # next episode's first pose instead: two more writes than low-level steps.
        assert decisions <= clock.low_steps <= 10 * decisions
        assert clock.calls["acoustic_map"] == 2 + clock.low_steps
    wall = sum(clock.seconds.values()) + 0.25
    out = clock.breakdown(wall, decisions)
    assert out["other"] == pytest.approx(250.0 / decisions, abs=1e-3)
    assert sum(out.values()) == pytest.approx(1000 * wall / decisions, abs=0.01)
    assert list(out)[:-1] == sorted(list(out)[:-1], key=lambda k: -out[k])
    wrapped = list(clock._wrapped)
    assert (trainer.env, "step") in wrapped and (trainer.env.core, "depth") in wrapped and len(wrapped) >= 8
    clock.restore()
    assert not any(method in vars(obj) for obj, method in wrapped)  # every object has its class's methods again
    last = timed[-1]
    assert np.isfinite(float(last["policy_loss"]))
    # The reward is the mean over ended episodes: AV-NAV's oracle, acting in the first updates of its
    # cpu preset, has not reached a goal within 8 low-level steps.
    assert np.isfinite(float(last["reward"])) or int(last["episodes"]) == 0
