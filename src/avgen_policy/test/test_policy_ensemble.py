"""Seed ensembles (avgen_policy.ensemble): what they compute, how they are stored and loaded, and
that every tool that acts with a checkpoint acts with one."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from avgen_policy import checkpoint
from avgen_policy.agent import Agent
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config
from avgen_policy.ensemble import PolicyEnsemble
from avgen_policy.evaluation import evaluate
from avgen_policy.networks import MASKED, NUM_WAYPOINTS, STOP_INDEX
from avgen_sim.episodes import load_split


def _obs(batch: int, cfg, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    f, t = cfg.model.spectrogram_shape
    size, crop = cfg.model.map_size, cfg.model.acoustic_crop
    navigable = torch.rand(batch, NUM_WAYPOINTS, generator=g) > 0.6
    navigable[:, STOP_INDEX] = True
    return {
        "spectrogram": torch.rand(batch, f, t, 2, generator=g),
        "occupancy": (torch.rand(batch, 2, size, size, generator=g) > 0.5).float(),
        "acoustic": torch.rand(batch, crop, crop, generator=g) * 1e-3,
        "navigable": navigable,
    }


def _policies(cfg, seeds):
    out = []
    for s in seeds:
        torch.manual_seed(s)
        out.append(build_policy(cfg).eval())
    return out


def _save(tmp_path, name, policy, cfg):
    return checkpoint.save(tmp_path / name, checkpoint.model_payload(policy, cfg))


def test_ensemble_averages_log_probabilities_and_keeps_each_members_state() -> None:
    cfg = load_config("av_wan", "cpu")
    a, b = _policies(cfg, (0, 1))
    ens = PolicyEnsemble([a, b])
    obs, masks = _obs(3, cfg), torch.zeros(3)
    state = ens.initial_state(3)
    assert state.shape == (1, 3, 2 * cfg.model.hidden)
    with torch.no_grad():
        logp, value, new_state, _ = ens(obs, state, masks)
        la, va, sa, _ = a(obs, a.initial_state(3), masks)
        lb, vb, sb, _ = b(obs, b.initial_state(3), masks)
    expected = (torch.log_softmax(la, -1) + torch.log_softmax(lb, -1)) / 2
    assert torch.allclose(logp, expected) and torch.allclose(value, (va + vb) / 2)
    assert torch.equal(new_state, torch.cat([sa, sb], -1))  # each member's own GRU state, side by side
    # a masked waypoint stays out of reach: the agent never picks one
    blocked = ~obs["navigable"]
    assert (logp[blocked] < MASKED / 4).all()
    actions = Agent(ens, 3, deterministic=True).act({k: v.numpy() for k, v in obs.items()})[0]
    assert obs["navigable"][torch.arange(3), torch.as_tensor(actions)].all()
    # two copies of one policy act exactly as that policy
    twin = PolicyEnsemble([a, a])
    with torch.no_grad():
        assert torch.allclose(twin(obs, twin.initial_state(3), masks)[0], torch.log_softmax(la, -1), atol=1e-6)


def test_each_member_carries_its_own_state_across_steps() -> None:
    """Members of different widths stepped three times with their memory kept (masks 1): the
    ensemble equals running them apart, so the state split cannot swap or mis-size halves."""
    small = load_config("av_wan", "cpu", {"model": {"hidden": 32}})
    wide = load_config("av_wan", "cpu")
    a, b = _policies(small, (7,))[0], _policies(wide, (8,))[0]
    ens = PolicyEnsemble([a, b])
    state, sa, sb = ens.initial_state(2), a.initial_state(2), b.initial_state(2)
    assert state.shape == (1, 2, 32 + wide.model.hidden)
    with torch.no_grad():
        for step in range(3):
            obs, masks = _obs(2, wide, seed=10 + step), torch.ones(2) if step else torch.zeros(2)
            logp, _, state, _ = ens(obs, state, masks)
            la, _, sa, _ = a(obs, sa, masks)
            lb, _, sb, _ = b(obs, sb, masks)
            assert torch.allclose(logp, (torch.log_softmax(la, -1) + torch.log_softmax(lb, -1)) / 2, atol=1e-6)
            assert torch.allclose(state, torch.cat([sa, sb], -1), atol=1e-6)
    assert not torch.allclose(sa, torch.zeros_like(sa))  # the memory did move


def test_members_of_different_kinds_are_refused() -> None:
    wan = build_policy(load_config("av_wan", "cpu"))
    nav = build_policy(load_config("av_nav", "cpu"))
    with pytest.raises(ValueError, match="member 1 is an av_nav policy"):
        PolicyEnsemble([wan, nav])
    with pytest.raises(ValueError, match="at least 2 members"):
        PolicyEnsemble([wan])


def test_an_ensemble_file_round_trips_and_its_members_come_back(tmp_path) -> None:
    cfg = load_config("av_gen", "cpu")
    other = load_config("av_gen", "cpu", {"train": {"seed": 1}, "model": {"goal_head": True}})  # a member may differ
    a, b = _policies(cfg, (0,))[0], _policies(other, (1,))[0]
    paths = [_save(tmp_path, "a.pt", a, cfg), _save(tmp_path, "b.pt", b, other)]
    members = [checkpoint.load(p)[0] for p in paths]
    path = checkpoint.save(tmp_path / "ens.pt", checkpoint.ensemble_payload(members, paths))
    torch.load(path, weights_only=True)  # still data only
    policy, config, data = checkpoint.load_policy(path, expect_agent="av_gen")
    assert isinstance(policy, PolicyEnsemble) and config == cfg and checkpoint.is_ensemble(data)
    obs, masks = _obs(2, cfg, seed=3), torch.ones(2)
    with torch.no_grad():
        got = policy(obs, policy.initial_state(2), masks)[0]
        want = (torch.log_softmax(a(obs, a.initial_state(2), masks)[0], -1)
                + torch.log_softmax(b(obs, b.initial_state(2), masks)[0], -1)) / 2  # fmt: skip
    assert torch.allclose(got, want)
    one, one_cfg = checkpoint.member(data, 1, path)
    assert one_cfg == other and one_cfg.model.goal_head
    for k, v in b.state_dict().items():
        assert torch.equal(one["model"][k], v)
    with pytest.raises(checkpoint.CheckpointError, match="has no member 2"):
        checkpoint.member(data, 2, path)
    with pytest.raises(checkpoint.CheckpointError, match="already an ensemble"):
        checkpoint.ensemble_payload([data, members[0]], [path, paths[0]])


def test_members_that_see_different_observations_are_a_clear_error(tmp_path) -> None:
    cfg = load_config("av_wan", "cpu")
    wide = load_config("av_wan", "cpu", {"env": {"map_crop": 128, "map_pool": 2}})
    paths = [_save(tmp_path, "a.pt", build_policy(cfg), cfg), _save(tmp_path, "w.pt", build_policy(wide), wide)]
    members = [checkpoint.load(p)[0] for p in paths]
    with pytest.raises(checkpoint.CheckpointError, match=r"env\.map_crop = 128 where member 0 has 192"):
        checkpoint.ensemble_payload(members, paths)
    nav = load_config("av_nav", "cpu")
    members[1] = checkpoint.load(_save(tmp_path, "n.pt", build_policy(nav), nav))[0]
    with pytest.raises(checkpoint.CheckpointError, match="one agent kind"):
        checkpoint.ensemble_payload(members, paths)
    # a damaged member list in a file: refused on loading, with the file's name
    good = checkpoint.ensemble_payload([checkpoint.load(paths[0])[0]] * 2, [paths[0]] * 2)
    bad = checkpoint.save(tmp_path / "bad.pt", {**good, "member_configs": good["member_configs"][:1]})
    with pytest.raises(checkpoint.CheckpointError, match=r"bad\.pt: an ensemble needs a list of at least 2"):
        checkpoint.load(bad)  # the config-only readers (stack, replay) see it too


def test_evaluate_runs_an_ensemble_file_and_a_twin_ensemble_matches_its_member(tmp_path) -> None:
    cfg = load_config("av_wan", "cpu", {"env": {"max_steps": 40}})  # short episodes: a fast test
    (policy,) = _policies(cfg, (4,))
    single = _save(tmp_path, "one.pt", policy, cfg)
    data = checkpoint.load(single)[0]
    twin = checkpoint.save(tmp_path / "twin.pt", checkpoint.ensemble_payload([data, data], [single, single]))
    episodes = load_split("val_unheard")[:3]
    rows_one, _, kind = evaluate(str(single), episodes, num_envs=3, progress=False)
    rows_twin, _, kind_twin = evaluate(str(twin), episodes, num_envs=3, progress=False)
    assert kind == kind_twin == "av_wan"
    assert [r["success"] for r in rows_twin] == [r["success"] for r in rows_one]
    assert np.allclose([r["spl"] for r in rows_twin], [r["spl"] for r in rows_one])


def test_evaluate_tool_takes_several_checkpoints_as_one_ensemble(tmp_path, capsys) -> None:
    import json

    from avgen_policy.tools import evaluate as evaluate_tool

    cfg = load_config("av_wan", "cpu", {"env": {"max_steps": 40}})
    a, b = _policies(cfg, (5, 6))
    paths = [str(_save(tmp_path, "a.pt", a, cfg)), str(_save(tmp_path, "b.pt", b, cfg))]
    out = tmp_path / "e.json"
    argv = ["--split", "val_unheard", "--episodes", "2", "--envs", "2", "--json", str(out)]
    assert evaluate_tool.main(["--checkpoint", paths[0], "--checkpoint", paths[1], *argv]) == 0
    result = json.loads(out.read_text())
    assert result["agent"] == "av_wan (ensemble of a, b)" and len(result["rows"]) == 2
    assert result["checkpoints"] == paths
    assert "| av_wan (ensemble of a, b) | val_unheard | 2 |" in capsys.readouterr().out
    assert evaluate_tool.main(["--checkpoint", "random", "--checkpoint", paths[0], *argv]) == 1
    assert "an ensemble takes checkpoints, not the reference agents" in capsys.readouterr().err
    assert evaluate_tool.main(["--checkpoint", paths[0], "--checkpoint", paths[1], "--goal-greedy", *argv]) == 1
    assert "an ensemble has no goal head" in capsys.readouterr().err
    # two runs' last.pt: the label names their folders
    for run, p in zip(("s0", "s1"), paths, strict=True):
        (tmp_path / run).mkdir()
        (tmp_path / run / "last.pt").write_bytes((tmp_path / p).read_bytes())
    lasts = [str(tmp_path / run / "last.pt") for run in ("s0", "s1")]
    assert evaluate_tool.main(["--checkpoint", lasts[0], "--checkpoint", lasts[1], *argv]) == 0
    assert json.loads(out.read_text())["agent"] == "av_wan (ensemble of s0/last, s1/last)"


def test_a_fine_tune_starts_from_one_members_weights_and_records_them(tmp_path) -> None:
    """train.init / train.init_member: a new run begins with member 1's weights (not member 0's,
    not random ones) and its checkpoints say where they came from; weights of another model
    section, a member the file lacks, or a member index of a one-policy file are refused."""
    from avgen_policy.trainer import Trainer

    small = {
        "ppo": {"num_envs": 2, "num_steps": 2, "updates": 1, "minibatches": 1},
        "imitation": {"updates": 1, "probe_goal": True, "replay": 0},
        "model": {"hidden": 32},
        "train": {"val_every": 10**6, "val_episodes": 1, "checkpoint_every": 50, "nproc": 1},
    }
    cfg = load_config("av_wan", "cpu", small)
    a, b = _policies(cfg, (0, 1))
    paths = [_save(tmp_path, f"m{i}.pt", p, cfg) for i, p in enumerate((a, b))]
    members = [checkpoint.load(p)[0] for p in paths]
    shipped = checkpoint.save(tmp_path / "both.pt", checkpoint.ensemble_payload(members, paths))
    made = ["ros2 run avgen_policy train --config av_wan --seed 0", "ros2 run avgen_policy ship_model --name both"]
    evaluated = "ros2 run avgen_policy evaluate --checkpoint both --split test_heard"
    (tmp_path / "both.json").write_text(json.dumps({"commands": [*made, evaluated]}))  # its card
    eps = load_split("val_unheard")[:2]

    def trainer(out: str, **init):
        over = {**small, "train": {**small["train"], **init}}
        return Trainer(load_config("av_wan", "cpu", over), tmp_path / out, progress=False, episodes=eps)

    t = trainer("ft", init=str(shipped), init_member=1)
    for (name, mine), theirs in zip(t.policy.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(mine, theirs), name
    assert t.init_source["member"] == 1 and t.init_source["path"] == str(shipped)
    assert t.init_source["commands"] == made  # how those weights were made, from the card beside them
    t.run()
    data, _ = checkpoint.load(tmp_path / "ft" / "last.pt")
    assert data["init"]["member"] == 1 and data["init"]["path"] == str(shipped)
    # a resumed fine-tune goes on from its own last.pt, not from the weights it began with
    more = {**small, "ppo": {**small["ppo"], "updates": 2}, "imitation": {**small["imitation"], "updates": 2}}
    more["train"] = {**small["train"], "init": str(shipped), "init_member": 1}
    resumed = Trainer(load_config("av_wan", "cpu", more), tmp_path / "ft", resume=True, progress=False, episodes=eps)
    for name, value in resumed.policy.state_dict().items():
        assert torch.equal(value, data["model"][name]), name
    began = b.state_dict()
    assert not all(torch.equal(v, began[k]) for k, v in resumed.policy.state_dict().items())  # it trained
    assert resumed.init_source["member"] == 1  # and it still says where the run began
    with pytest.raises(checkpoint.CheckpointError, match="has no member 2"):
        trainer("bad_member", init=str(shipped), init_member=2)
    with pytest.raises(checkpoint.CheckpointError, match=r"train\.init_member must be 0"):
        trainer("one_policy", init=str(paths[0]), init_member=1)
    other = load_config(
        "av_wan", "cpu", {**small, "model": {"hidden": 16}, "train": {**small["train"], "init": str(paths[0])}}
    )
    with pytest.raises(checkpoint.CheckpointError, match=r"model\.hidden = 32 there, 16 here"):
        Trainer(other, tmp_path / "other", progress=False, episodes=eps)
