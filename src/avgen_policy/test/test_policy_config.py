"""Configs: every agent and ablation under both presets; early, named errors; checkpoints."""

from __future__ import annotations

import pytest
import torch

from avgen_common.config import ConfigError
from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import available, load_config

REQUIRED = {
    "av_nav",
    "av_wan",
    "av_gen",
    "av_gen_no_aug",
    "av_gen_no_afso",
    "av_gen_no_bs",
    "av_gen_no_ph",
    "av_gen_mixup_only",
    "av_gen_reverse_only",
}


def test_every_agent_and_ablation_has_both_presets():
    assert set(available()) >= REQUIRED
    for name in available():
        paper, cpu = load_config(name, "paper"), load_config(name, "cpu")
        assert paper.agent == cpu.agent
        assert (
            paper.ppo.updates * paper.ppo.num_envs * paper.ppo.num_steps
            > cpu.ppo.updates * cpu.ppo.num_envs * cpu.ppo.num_steps
        )
    gen = load_config("av_gen", "paper")
    assert (gen.afso.enabled, gen.afso.weight, gen.afso.temperature, gen.afso.batch) == (True, 0.1, 0.07, 256)
    assert (gen.augment.mixup, gen.augment.reverse, gen.augment.alpha, gen.augment.reverse_prob) == (
        True,
        True,
        1.0,
        0.5,
    )
    assert (gen.ppo.num_envs, gen.ppo.num_steps, gen.ppo.updates, gen.ppo.clip, gen.ppo.lr) == (
        5,
        150,
        10000,
        0.1,
        2.5e-4,
    )
    assert (
        load_config("av_nav", "paper").ppo.entropy_coef == 0.2
        and load_config("av_nav", "paper").env.distance_reward_scale == 1.0
    )
    assert not load_config("av_gen_no_aug", "cpu").augment.mixup and load_config("av_gen_no_aug", "cpu").afso.enabled
    assert not load_config("av_gen_no_afso", "cpu").afso.enabled
    assert not load_config("av_gen_no_bs", "cpu").afso.batch_sampling
    assert not load_config("av_gen_no_ph", "cpu").afso.projection_head
    assert not load_config("av_gen_mixup_only", "cpu").augment.reverse
    assert not load_config("av_gen_reverse_only", "cpu").augment.mixup
    rel = load_config("av_gen_released", "cpu")
    assert not rel.afso.projection_head and rel.afso.weight == 0.2


def test_a_partial_augment_section_does_not_turn_the_thesis_augmentation_on():
    """AV-WaN has no mix-up or reversal (the thesis' AV-GeN augmentation), also when a config or
    ``--set`` names other keys of the section; the cpu recipe's generated sounds go to both agents."""
    wan = load_config("av_wan", "cpu", {"augment": {"generated": 0.25}})
    assert (wan.augment.mixup, wan.augment.reverse, wan.augment.generated) == (False, False, 0.25)
    for preset in ("paper", "cpu"):
        assert not load_config("av_wan", preset).augment.mixup and not load_config("av_nav", preset).augment.reverse
    assert load_config("av_wan", "paper").augment.generated == 0.0  # the thesis' presets hear the bank only
    gen, wan = load_config("av_gen", "cpu"), load_config("av_wan", "cpu")
    assert gen.augment.mixup and gen.augment.reverse and gen.augment.generated == wan.augment.generated > 0


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"ppo": {"lr2": 1}}, r"unknown key 'ppo\.lr2'"),
        ({"ppo": {"num_envs": "four"}}, r"ppo\.num_envs: expected an integer"),
        ({"model": {"hidden": 1.5}}, r"model\.hidden: expected an integer"),
        ({"env": {"onset_mode": "loud"}}, r"env\.onset_mode: must be one of"),
        ({"afso": {"enabled": "yes"}}, r"afso\.enabled: expected true or false"),
        ({"env": {"map_pool": 2}}, r"model\.map_size .* must equal"),
        ({"env": {"max_geodesic": 12.0, "min_geodesic": 12.0}}, r"max_geodesic \(12\.0\) must exceed min_geodesic"),
        ({"imitation": {"beta_start": 2.0}}, r"imitation\.beta_start must be in 0\.\.1"),
        ({"env": {"min_geodesic": -1.0}}, r"min_geodesic must be at least 0"),
        ({"model": {"act_temperature": -0.3}}, r"act_temperature must be 0 \(the argmax\) or positive"),
    ],
)
def test_bad_config_values_fail_early_naming_the_key(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_config("av_gen", "cpu", overrides)


def test_unknown_config_and_preset(tmp_path):
    with pytest.raises(ConfigError, match="unknown config 'av_gem'"):
        load_config("av_gem")
    with pytest.raises(ConfigError, match="unknown preset 'gpu'"):
        load_config("av_gen", "gpu")
    bad = tmp_path / "mine.yaml"
    bad.write_text("agent: av_wan\nbase: {ppo: {clip: 0.2}}\nextra: 1\n")
    with pytest.raises(ConfigError, match="unknown key 'extra'"):
        load_config(str(bad))


def test_checkpoint_round_trip_and_bad_checkpoints(tmp_path):
    cfg = load_config("av_wan", "cpu")
    policy = build_policy(cfg)
    path = checkpoint.save(tmp_path / "m.pt", checkpoint.model_payload(policy, cfg))
    torch.load(path, weights_only=True)  # data only, no code
    loaded, loaded_cfg, _ = checkpoint.load_policy(path)
    assert loaded_cfg == cfg
    for a, b in zip(policy.state_dict().values(), loaded.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    with pytest.raises(checkpoint.CheckpointError, match="an av_wan checkpoint, but an av_gen one is needed"):
        checkpoint.load(path, expect_agent="av_gen")
    with pytest.raises(checkpoint.CheckpointError, match="checkpoint not found"):
        checkpoint.load(tmp_path / "none.pt")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(checkpoint.CheckpointError, match="not a readable checkpoint"):
        checkpoint.load(corrupt)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(checkpoint.CheckpointError, match="not an avgen-checkpoint file"):
        checkpoint.load(other)
    with pytest.raises(checkpoint.CheckpointError, match="unknown model 'av_zzz'"):
        checkpoint.load("av_zzz")


def test_weights_of_another_shape_or_network_are_a_clear_error(tmp_path):
    cfg = load_config("av_wan", "cpu")
    small = load_config("av_wan", "cpu", {"model": {"hidden": 16}})
    data, _ = checkpoint.load(checkpoint.save(tmp_path / "s.pt", checkpoint.model_payload(build_policy(small), small)))
    policy = build_policy(cfg)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    with pytest.raises(
        checkpoint.CheckpointError, match=r"s\.pt: weights do not fit the av_wan net \(missing or wrong"
    ):
        checkpoint.load_weights(policy, data, tmp_path / "s.pt", "the av_wan net")
    gen = load_config("av_gen", "cpu")
    gen_data, _ = checkpoint.load(checkpoint.save(tmp_path / "g.pt", checkpoint.model_payload(build_policy(gen), gen)))
    with pytest.raises(checkpoint.CheckpointError, match=r"unexpected \['head\."):  # AFSO's projection head
        checkpoint.load_weights(build_policy(cfg), gen_data, tmp_path / "g.pt", "an av_wan")
    checkpoint.load_weights(policy, {"model": before}, tmp_path / "same.pt", "the av_wan net")  # fits: no error
    assert all(torch.equal(v, before[k]) for k, v in policy.state_dict().items())


def test_reading_a_config_and_refusing_bad_arguments_do_not_import_torch():
    """Every command reads its config first; a typo must fail in a fraction of a second, not after
    torch's seconds of start-up (the config's sections live outside the torch modules)."""
    import subprocess
    import sys

    script = (
        "import sys\n"
        "from avgen_policy.config import load_config\n"
        "load_config('av_gen', 'cpu', {})\n"
        "from avgen_policy.tools import train\n"
        "rc = train.main(['--config', 'av_gem'])\n"
        "assert rc == 1, rc\n"
        "print('torch' in sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False", "reading a config or refusing a bad one imported torch"
    assert "unknown config 'av_gem'" in r.stderr


def _fixed_policy(logits: torch.Tensor, stop_action: int | None = None) -> torch.nn.Module:
    """A recurrent-policy stand-in that always returns ``logits`` (one row per env)."""

    class Fixed(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))
            if stop_action is not None:
                self.stop_action = stop_action

        def initial_state(self, n: int) -> torch.Tensor:
            return torch.zeros(n, 1)

        def forward(self, obs, state, masks):
            return logits, torch.zeros(len(logits)), state, None

    return Fixed()


def test_how_each_agent_acts_outside_training():
    """acting(): AV-NAV samples at 1 whatever its model says; a waypoint agent takes the argmax at
    act_temperature 0 (the default) and samples at a positive one; an override wins; a negative
    temperature is refused. The Agent draws from softmax(logits / T): a low T nearly always
    picks the argmax, T = 1 spreads over the waypoints, and the same seed draws the same."""
    import torch

    from avgen_policy.agent import Agent, acting

    nav, gen = load_config("av_nav", "cpu"), load_config("av_gen", "cpu")
    cold = load_config("av_gen", "cpu", {"model": {"act_temperature": 0.3}})
    assert acting(nav) == acting(nav, 0.0) == {"deterministic": False, "temperature": 1.0}
    assert acting(gen) == {"deterministic": True, "temperature": 1.0, "stop_offset": 0.0}
    assert acting(cold) == {"deterministic": False, "temperature": 0.3, "stop_offset": 0.0}
    assert acting(cold, 0.0) == acting(gen)
    assert acting(gen, 0.5) == {"deterministic": False, "temperature": 0.5, "stop_offset": 0.0}
    with pytest.raises(ValueError, match="temperature must be 0"):
        acting(gen, -1.0)
    with pytest.raises(ValueError, match="temperature must be positive"):
        Agent(None, 1, temperature=0.0)

    logits = torch.log_softmax(torch.tensor([[2.0, 1.0, 0.5, 0.0]]).repeat(400, 1), dim=-1)

    def draws(temperature: float, seed: int = 0):
        agent = Agent(_fixed_policy(logits), 400, seed=seed, temperature=temperature)
        return agent.act({})[0]

    assert (draws(0.05) == 0).mean() > 0.99
    assert 0.4 < (draws(1.0) == 0).mean() < 0.7  # softmax([2, 1, 0.5, 0]) puts 0.57 on the first
    assert (draws(0.3) == 0).mean() > (draws(1.0) == 0).mean()
    assert (draws(0.3, seed=4) == draws(0.3, seed=4)).all()


def test_a_stop_offset_moves_the_stop_decision_only():
    """model.act_stop_offset (evaluate --stop-offset, ship_model --act-stop-offset) is added to
    STOP's logit when a waypoint agent acts: below 0 STOP needs more certainty, the other
    waypoints keep their odds among themselves; it comes from the model unless overridden, and a
    NaN or an offset for a policy without STOP is refused."""
    import torch

    from avgen_policy.agent import Agent, acting

    shy = load_config("av_gen", "cpu", {"model": {"act_temperature": 0.3, "act_stop_offset": -1.0}})
    assert acting(shy) == {"deterministic": False, "temperature": 0.3, "stop_offset": -1.0}
    assert acting(shy, stop_offset=0.5)["stop_offset"] == 0.5
    assert "stop_offset" not in acting(load_config("av_nav", "cpu"))
    with pytest.raises(ConfigError, match="act_stop_offset is for the waypoint agents"):
        load_config("av_nav", "cpu", {"model": {"act_stop_offset": -1.0}})
    with pytest.raises(ConfigError, match="probe_goal needs a waypoint agent"):
        load_config("av_nav", "cpu", {"imitation": {"probe_goal": True}})
    with pytest.raises(ConfigError, match=r"init_member 2 needs train\.init"):
        load_config("av_gen", "cpu", {"train": {"init_member": 2}})
    with pytest.raises(ConfigError, match="act_stop_offset must be a finite number"):
        load_config("av_gen", "cpu", {"model": {"act_stop_offset": float("nan")}})
    with pytest.raises(ValueError, match="stop offset must be a finite number"):
        acting(shy, stop_offset=float("inf"))

    # STOP (index 0 here) leads by 1 nat; the other three are 0.8 / 0.2 / 0.0
    logits = torch.tensor([[1.0, 0.8, 0.2, 0.0]]).repeat(2000, 1)

    def act(**kw):
        return Agent(_fixed_policy(logits, stop_action=0), 2000, seed=1, **kw).act({})[0]

    assert (act(deterministic=True) == 0).all()  # the argmax STOPs
    assert (act(deterministic=True, stop_offset=-0.5) == 1).all()  # now the best other waypoint wins
    plain, shy_draws = act(temperature=0.3), act(temperature=0.3, stop_offset=-1.0)
    assert (plain == 0).mean() > 0.5 > (shy_draws == 0).mean()
    others = [(shy_draws == a).sum() for a in (1, 2, 3)]
    assert others[0] > others[1] > others[2]  # the ranking of the others stays
    assert (logits[:, 0] == 1.0).all()  # the policy's own output is not changed
    with pytest.raises(ValueError, match="stop_offset needs a policy with a STOP action"):
        Agent(torch.nn.Linear(1, 1), 1, stop_offset=-1.0)
