"""train / evaluate on bad input: a clear one-line error naming what is wrong, a non-zero exit,
no traceback, and nothing started or overwritten."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from avgen_policy import checkpoint
from avgen_policy.builders import build_policy
from avgen_policy.config import load_config
from avgen_sim import machine


def run(tool: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", f"avgen_policy.tools.{tool}", *args], capture_output=True, text=True, timeout=300
    )


def assert_clear_failure(r: subprocess.CompletedProcess, *needles: str) -> None:
    assert r.returncode != 0, r.stdout
    assert "Traceback" not in r.stderr, r.stderr
    for needle in needles:
        assert needle in r.stderr, r.stderr


@pytest.fixture(scope="module")
def av_wan_run(tmp_path_factory) -> Path:
    """A run folder holding an AV-WaN last.pt (of a 2-process run)."""
    out = tmp_path_factory.mktemp("run")
    cfg = load_config("av_wan", "cpu", {"train": {"nproc": 2}})
    checkpoint.save(out / "last.pt", checkpoint.model_payload(build_policy(cfg), cfg))
    return out


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "ppo.lrr=0.1"], "unknown key 'ppo.lrr'"),
        (["--set", "ppo.lrr=0.1", "--set", "ppo.lr=1e-3"], "unknown key 'ppo.lrr'"),  # a second --set adds
        (["--set", "ppo.num_envs=four"], "ppo.num_envs: expected an integer"),
        (["--set", "ppo.lr"], "--set expects key=value"),
        (["--config", "av_gem"], "unknown config 'av_gem'"),
    ],
)
def test_train_rejects_bad_config(args: list[str], needle: str, tmp_path: Path) -> None:
    r = run("train", "--config", "av_gen", *args, "--out", str(tmp_path / "o"))
    assert_clear_failure(r, needle)
    assert not (tmp_path / "o" / "train.csv").exists()


def test_train_rejects_a_yaml_with_an_unknown_key(tmp_path: Path) -> None:
    mine = tmp_path / "mine.yaml"
    mine.write_text("inherits: av_wan\nagent: av_wan\nbase: {ppo: {clipp: 0.3}}\n")
    assert_clear_failure(run("train", "--config", str(mine), "--out", str(tmp_path / "o")), "clipp")


def test_train_resume_refuses_a_run_of_another_agent(av_wan_run: Path) -> None:
    r = run("train", "--config", "av_gen", "--resume", "--out", str(av_wan_run))
    assert_clear_failure(r, "an av_wan checkpoint, but an av_gen one is needed")


def test_train_resume_refuses_another_process_count(av_wan_run: Path) -> None:
    """--nproc is part of the run's config (each process adds ppo.num_envs envs to an update)."""
    r = run("train", "--config", "av_wan", "--resume", "--nproc", "3", "--out", str(av_wan_run))
    assert_clear_failure(r, "another config (train.nproc was 2, now 3)", "--nproc")
    r = run("train", "--config", "av_wan", "--resume", "--nproc", "2", "--set", "ppo.lr=1e-3", "--out", str(av_wan_run))
    assert_clear_failure(r, "(ppo.lr was 0.0007, now 0.001)")


@pytest.mark.parametrize(
    ("args", "nproc"), [([], 1), (["--nproc", "2"], 2), (["--set", "train.nproc=3"], 3), (["--nproc", "4"], 4)]
)
def test_nproc_comes_from_the_preset_unless_given(args: list[str], nproc: int) -> None:
    r = run("train", "--config", "av_gen", *args, "--print-config")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["train"]["nproc"] == nproc


@pytest.mark.parametrize("args", [["--nproc", "0"], ["--set", "train.nproc=0"]])
def test_train_rejects_no_processes(args: list[str], tmp_path: Path) -> None:
    assert_clear_failure(run("train", "--config", "av_gen", *args, "--out", str(tmp_path / "o")), "at least 1")
    assert not (tmp_path / "o").exists()


def test_train_refuses_to_overwrite_a_run(av_wan_run: Path) -> None:
    before = (av_wan_run / "last.pt").read_bytes()
    assert_clear_failure(run("train", "--config", "av_wan", "--out", str(av_wan_run)), "--resume")
    assert (av_wan_run / "last.pt").read_bytes() == before


def test_train_resume_without_a_run(tmp_path: Path) -> None:
    assert_clear_failure(run("train", "--config", "av_wan", "--resume", "--out", str(tmp_path)), "nothing to resume")


def test_train_refuses_weights_a_fine_tune_cannot_start_from_before_writing_anything(
    av_wan_run: Path, tmp_path: Path
) -> None:
    """train.init of another agent or of another model section: one line, and no run folder
    (no command.txt that a card would later cite for a run that never began)."""
    init = f"train.init={av_wan_run / 'last.pt'}"
    r = run("train", "--config", "av_gen", "--set", init, "--out", str(tmp_path / "a"))
    assert_clear_failure(r, "an av_wan checkpoint, but an av_gen one is needed")
    r = run("train", "--config", "av_wan", "--set", init, "model.hidden=64", "--out", str(tmp_path / "b"))
    assert_clear_failure(r, "was trained otherwise: model.hidden = 128 there, 64 here")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.mark.parametrize("kind", ["missing", "corrupt", "not_ours"])
def test_evaluate_rejects_bad_checkpoints(kind: str, tmp_path: Path) -> None:
    path = tmp_path / "model.pt"
    if kind == "corrupt":
        path.write_bytes(b"\x80\x02 definitely not a torch file")
    elif kind == "not_ours":
        import torch

        torch.save({"weights": torch.zeros(2)}, path)
    r = run(
        "evaluate",
        "--checkpoint",
        str(path),
        "--split",
        "test_unheard",
        "--episodes",
        "2",
        "--json",
        str(tmp_path / "r.json"),
    )
    assert_clear_failure(r, "model.pt")
    assert not (tmp_path / "r.json").exists()


def test_evaluate_rejects_an_empty_sound_folder(av_wan_run: Path, tmp_path: Path) -> None:
    empty = tmp_path / "sounds"
    empty.mkdir()
    (empty / "notes.txt").write_text("no audio here")
    r = run("evaluate", "--checkpoint", str(av_wan_run / "last.pt"), "--sounds", str(empty), "--episodes", "2")
    assert_clear_failure(r, str(empty))


def test_evaluate_reference_agent_writes_json(tmp_path: Path) -> None:
    r = run(
        "evaluate",
        "--checkpoint",
        "oracle",
        "--split",
        "test_unheard",
        "--episodes",
        "3",
        "--json",
        str(tmp_path / "oracle.json"),
        "--by",
        "family",
        "--by",
        "scene",
        "--by",
        "family",
    )
    assert r.returncode == 0, r.stderr
    result = json.loads((tmp_path / "oracle.json").read_text())
    assert result["sr"]["mean"] == 1.0 and len(result["rows"]) == 3
    lo, hi = result["sr"]["ci95"]
    assert 0.0 < lo < 1.0 and hi == 1.0
    assert "| oracle | test_unheard | 3 |" in r.stdout
    assert result["outcomes"]["success"] == {"episodes": 3}  # the oracle always stops on the goal
    assert all(row["reached_goal"] for row in result["rows"])
    assert "outcomes: 3 found; 0 wrong STOPs; 0 at the step limit" in r.stdout
    # --by family: the same episodes per sound family, in the printout and the .md beside the JSON
    families = result["by"]["family"]
    assert sum(g["episodes"] for g in families) == 3 and all(g["sr"]["mean"] == 1.0 for g in families)
    assert r.stdout.count("| family | episodes | SR % | SPL % |") == 1  # asked twice, given once
    assert list(result["by"]) == ["family", "scene"] and sum(g["episodes"] for g in result["by"]["scene"]) == 3
    assert f"| {families[0]['group']} | {families[0]['episodes']} |" in (tmp_path / "oracle.md").read_text()


def test_evaluate_in_two_processes_gives_the_same_rows_and_exits_cleanly(tmp_path: Path) -> None:
    """--nproc splits the episodes over worker processes: the rows come back in episode order and
    equal the one-process rows, and the workers shut down without a leaked-semaphore warning."""
    rows = {}
    for nproc in ("1", "2"):
        out = tmp_path / f"oracle_{nproc}.json"
        args = ["--checkpoint", "oracle", "--split", "val_unheard", "--episodes", "4", "--nproc", nproc]
        r = run("evaluate", *args, "--json", str(out))
        assert r.returncode == 0, r.stderr
        assert "leaked" not in r.stderr, r.stderr
        rows[nproc] = json.loads(out.read_text())["rows"]
    assert [row["episode_id"] for row in rows["2"]] == [f"val_unheard/{i:04d}" for i in range(4)]
    assert rows["2"] == rows["1"]


def test_evaluate_stop_offset_reaches_every_process_and_is_refused_where_it_means_nothing(
    av_wan_run: Path, tmp_path: Path
) -> None:
    """--stop-offset goes to each worker process: at -50 an (untrained) waypoint agent never STOPs,
    so every episode runs to the step limit; AV-NAV and the reference agents refuse it."""
    out = tmp_path / "shy.json"
    args = ["--checkpoint", str(av_wan_run / "last.pt"), "--split", "val_unheard", "--episodes", "2"]
    r = run("evaluate", *args, "--nproc", "2", "--stop-offset", "-50", "--json", str(out))
    assert r.returncode == 0, r.stderr
    result = json.loads(out.read_text())
    assert result["acting"]["stop_offset"] == -50.0 and result["nproc"] == 2
    assert result["outcomes"]["max_steps"]["episodes"] == 2, result["outcomes"]
    for agent in ("av_nav", "oracle"):
        r = run("evaluate", "--checkpoint", agent, "--episodes", "1", "--stop-offset", "-1")
        assert_clear_failure(r, "--stop-offset is for AV-WaN / AV-GeN checkpoints")


def test_ship_model_writes_weights_and_card(av_wan_run: Path, tmp_path: Path) -> None:
    (av_wan_run / "command.txt").write_text("ros2 run avgen_policy train --config av_wan --out somewhere\n")
    r = run(
        "ship_model", "--run", str(av_wan_run), "--name", "tiny", "--episodes", "2", "--out", str(tmp_path),
        "--act-temperature", "0.3", "--act-stop-offset", "-1",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    import torch

    data = torch.load(tmp_path / "tiny.pt", weights_only=True)
    assert set(data) >= {"agent", "config", "model", "provenance"} and "optimizer" not in data
    # --act-temperature: the shipped file samples its waypoints at 0.3, and its card says so
    assert data["config"]["model"]["act_temperature"] == 0.3
    assert checkpoint.load(str(tmp_path / "tiny.pt"))[1].model.act_temperature == 0.3
    assert checkpoint.load(str(tmp_path / "tiny.pt"))[1].model.act_stop_offset == -1.0  # --act-stop-offset
    card = json.loads((tmp_path / "tiny.json").read_text())
    assert card["agent"] == "av_wan" and card["config"]["name"] == "av_wan"
    for split in ("test_unheard", "test_heard"):
        m = card["evaluation"][split]
        assert m["episodes"] == 2 and 0.0 <= m["sr"]["ci95"][0] <= m["sr"]["mean"] <= m["sr"]["ci95"][1]
        assert sum(o["episodes"] for o in m["outcomes"].values()) == 2  # found, wrong STOP, step limit
    assert card["commands"][0] == "ros2 run avgen_policy train --config av_wan --out somewhere"
    assert (
        card["config"]["model"]["act_temperature"] == 0.3 and "model.act_temperature: 0.0 -> 0.3" in card["departures"]
    )
    assert any(
        c.startswith("ros2 run avgen_policy ship_model ") and c.endswith(" --act-temperature 0.3 --act-stop-offset -1")
        for c in card["commands"]
    )
    assert "model.act_stop_offset: 0.0 -> -1.0" in card["departures"]
    md = (tmp_path / "tiny.md").read_text()
    assert "| test_unheard | 2 |" in md
    assert md.count("How the episodes ended:") == 1
    for split in ("test_unheard", "test_heard"):  # the two episodes of each split, counted once
        o = card["evaluation"][split]["outcomes"]
        ended = re.search(rf"^- {split}: (\d+) found; (\d+) wrong STOPs.*; (\d+) at the step limit", md, re.M)
        assert ended, md
        assert [int(n) for n in ended.groups()] == [o[k]["episodes"] for k in ("success", "wrong_stop", "max_steps")]
    assert (
        "- PPO: 8 envs x 32 steps per update and process, 2 process(es) (DD-PPO), 4 epochs x 4 minibatches, "
        "lr 0.0007 and clip 0.2" in md
    )
    assert "entropy 0.02, GAE gamma 0.99 and lambda 0.5" in md
    assert "(linear decay over 300 updates, floor 0.2)" in md
    assert (
        "- imitation (DAgger on the geodesic waypoint oracle, `avgen_policy.imitation`): every update; "
        "the oracle acts with probability beta, 1 -> 0.5 over 100 updates, then held; no PPO updates" in md
    )
    assert card["training_machine"].startswith(machine.cpu_model())
    assert "- `imitation.updates: 0 -> 300`" in md and "- `model.hidden: 512 -> 128`" in md  # departures named
    assert not any(d.startswith("train.") for d in card["departures"])
    # a 2-process checkpoint without "metrics_of" predates the gathering of every process's episodes
    assert (
        "- plateau test of the training reward (`learning_curves`): no training log "
        "(the reward of the episodes of process 0)" in md
    )
    assert_clear_failure(run("ship_model", "--run", str(tmp_path / "nothing"), "--name", "x"), "no best.pt or last.pt")
    # --reevaluate: the card's evaluation on more episodes; the weights and the rest as shipped
    weights = (tmp_path / "tiny.pt").read_bytes()
    r = run("ship_model", "--reevaluate", "tiny", "--episodes", "3", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    again = json.loads((tmp_path / "tiny.json").read_text())
    assert (tmp_path / "tiny.pt").read_bytes() == weights
    for m in again["evaluation"].values():
        assert m["episodes"] == 3 and m["wall_s"] > 0
    assert again["provenance"] == card["provenance"] and again["config"] == card["config"]
    assert again["commands"][0] == card["commands"][0]
    assert "ros2 run avgen_policy ship_model --reevaluate tiny --episodes 3" in again["commands"]
    assert sum(" evaluate " in c for c in again["commands"]) == 2  # the old evaluate lines replaced, not added to
    assert "| test_unheard | 3 |" in (tmp_path / "tiny.md").read_text()
    assert_clear_failure(run("ship_model", "--reevaluate", "nope", "--out", str(tmp_path)), "no shipped model 'nope'")
    assert_clear_failure(
        run("ship_model", "--reevaluate", "tiny", "--name", "tiny", "--out", str(tmp_path)), "takes the shipped"
    )


def test_ship_model_ships_a_copy_taken_mid_run_with_the_logs_up_to_it(
    av_wan_run: Path, tmp_path: Path, monkeypatch
) -> None:
    """A checkpoint file chosen after the run (on more validation episodes than train's) is shipped
    with what made it: the card names the choice, and its validation rows and curves end there."""
    from avgen_policy.tools import ship_model

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    header = "update,decisions,elapsed_s,reward,spl,sr,distance_to_goal\n"
    (run_dir / "train.csv").write_text(
        header + "".join(f"{u},{256 * u},{10.0 * u},{u},0.1,0.2,3.0\n" for u in range(1, 101))
    )
    (run_dir / "val.csv").write_text(
        "update,decisions,elapsed_s,episodes,spl,sr,sna,distance_to_goal\n"
        + "".join(f"{u},{256 * u},{10.0 * u},50,0.1,0.2,0.1,4.0\n" for u in (25, 50, 75, 100))
    )
    data, _ = checkpoint.load(av_wan_run / "last.pt")
    (run_dir / "snap").mkdir()
    checkpoint.save(run_dir / "snap" / "u50.pt", {**data, "update": 50, "decisions": 12800})
    checkpoint.save(run_dir / "last.pt", {**data, "update": 100, "decisions": 25600})
    fake = {"episodes": 1, **{k: {"mean": 0.5, "ci95": [0.1, 0.9]} for k in ("sr", "spl", "sna")}}
    fake["distance_to_goal"] = {"mean": 1.0, "ci95": [0.5, 1.5]}
    monkeypatch.setattr(ship_model, "evaluate_splits", lambda *a: {s: dict(fake) for s in ship_model.SPLITS})
    drawn = []  # the last update of each curve drawn (train, val), instead of drawing PNGs
    monkeypatch.setattr(
        ship_model.curves,
        "draw",
        lambda logs, out, **kw: drawn.append([(g.train["update"].max(), g.val["update"].max()) for g in logs]),
    )

    base = ["--run", str(run_dir), "--name", "mid", "--out", str(tmp_path / "models")]
    assert ship_model.main([*base, "--checkpoint", "snap/u50.pt"]) == 1  # how it was chosen must be said
    assert not (tmp_path / "models" / "mid.json").exists()
    assert ship_model.main([*base, "--checkpoint", "snap/u60.pt", "--selected-by", "x"]) == 1  # no such file
    why = "best SR on 200 val_unheard episodes among copies every 25 updates"
    assert ship_model.main([*base, "--checkpoint", "snap/u50.pt", "--selected-by", why]) == 0
    card = json.loads((tmp_path / "models" / "mid.json").read_text())
    assert card["provenance"]["update"] == 50 and card["provenance"]["selected_by"] == why
    assert [int(r["update"]) for r in card["validation"]] == [25, 50]
    assert int(card["last_train_row"]["update"]) == 50 and card["logs_upto"] == 50
    md = (tmp_path / "models" / "mid.md").read_text()
    assert f"- checkpoint: update 50 of `{run_dir / 'snap' / 'u50.pt'}` ({why}); the logs below end at update 50" in md
    assert "75: " not in md.split("- validation during training")[1].splitlines()[0]
    assert (
        f"ros2 run avgen_policy ship_model --run {run_dir} --name mid --episodes 200 --checkpoint snap/u50.pt "
        f"--selected-by '{why}'" in card["commands"]
    )  # the command as one run's card has always given it
    assert list(card)[:6] == ["name", "agent", "preset", "file", "provenance", "training_machine"]
    assert drawn == [[(50, 50)], [(50, 50)]]  # both PNGs (against decisions and minutes) end there too
    # the default (best.pt, else last.pt) still shows the whole run
    assert ship_model.main([*base, "--checkpoint", "last"]) == 0
    card = json.loads((tmp_path / "models" / "mid.json").read_text())
    assert card["provenance"]["update"] == 100 and len(card["validation"]) == 4 and card["logs_upto"] is None
    assert drawn[-1] == [(100, 100)]


def test_ship_model_ships_a_seed_ensemble_of_runs(av_wan_run: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    """Several --run ship one file that acts as one policy; the card gives every member's training
    and the ensemble's evaluation, and mismatched arguments are clear errors."""
    from avgen_policy.ensemble import PolicyEnsemble
    from avgen_policy.tools import ship_model

    data, _ = checkpoint.load(av_wan_run / "last.pt")
    runs = []
    for seed in (0, 1):
        run_dir = tmp_path / f"s{seed}"
        (run_dir / "snap").mkdir(parents=True)
        (run_dir / "command.txt").write_text(f"ros2 run avgen_policy train --config av_wan --seed {seed}\n")
        # member 1 is a fine-tune (train.init): member 1 of an earlier ensemble, trained 115,200 decisions
        # ... which were themselves fine-tuned from a 300-update run's weights
        first = {
            "update": 300,
            "decisions": 76800,
            "wall_time_s": 1200.0,
            "seed": 7,
            "source": "r0/u300.pt",
            "git": "f",
        }
        began = {"update": 450, "decisions": 115200, "wall_time_s": 600.0, "seed": 1, "source": "r/u450.pt", "git": "d"}
        began["init"] = {"path": "models/older.pt", "member": 2, "git": "e", "provenance": first}
        made = ["ros2 run avgen_policy train --config av_wan --seed 9"]  # the commands of its card
        init = {"path": "models/old.pt", "member": 1, "git": "abc", "provenance": began, "commands": made}
        init = init if seed else None
        saved = {**data, "update": 50, "decisions": 12800, "seed": seed, "init": init}
        checkpoint.save(run_dir / "snap" / "u50.pt", saved)
        runs.append(run_dir)
    evaluated = []

    def fake_evaluation(path, *a):
        evaluated.append(checkpoint.load_policy(path)[0])
        m = {"episodes": 1, **{k: {"mean": 0.5, "ci95": [0.1, 0.9]} for k in ("sr", "spl", "sna", "distance_to_goal")}}
        return {s: dict(m) for s in ship_model.SPLITS}

    monkeypatch.setattr(ship_model, "evaluate_splits", fake_evaluation)
    monkeypatch.setattr(ship_model.curves, "draw", lambda *a, **k: None)
    out = tmp_path / "models"
    base = ["--name", "ens", "--out", str(out), "--run", str(runs[0]), "--run", str(runs[1])]
    why = "the copy at update 50"
    assert ship_model.main([*base, "--checkpoint", "snap/u50.pt"]) == 1  # how it was chosen must be said
    assert ship_model.main([*base, "--checkpoint", "snap/u50.pt", "--checkpoint", "last", "--checkpoint", "last"]) == 1
    assert not (out / "ens.json").exists()
    assert ship_model.main([*base, "--checkpoint", "snap/u50.pt", "--selected-by", why]) == 0
    assert isinstance(evaluated[-1], PolicyEnsemble) and len(evaluated[-1].members) == 2
    card = json.loads((out / "ens.json").read_text())
    assert [m["provenance"]["seed"] for m in card["members"]] == [0, 1]
    assert all(m["provenance"]["selected_by"] == why and m["logs_upto"] == 50 for m in card["members"])
    # what made the weights the fine-tune began from comes first, then each run's own commands
    assert card["commands"][:3] == [f"ros2 run avgen_policy train --config av_wan --seed {s}" for s in (9, 0, 1)]
    assert f"--run {runs[1]} --checkpoint snap/u50.pt" in card["commands"][3]
    md = (out / "ens.md").read_text()
    assert md == ship_model.markdown(card)
    assert "A seed ensemble of 2 av_wan policies" in md and "## Member 1: seed 1" in md
    # 2 x 12,800, and the 115,200 and 76,800 of the two trainings before the fine-tune
    assert "- all members together: 217,600 decisions" in md
    assert (
        "- fine-tuned from: member 1 of `models/old.pt` at git abc; they had trained 450 updates, 115,200 "
        "decisions, 10.0 min wall (seed 1, `r/u450.pt`, git d)\n  - which were fine-tuned from: member 2 of "
        "`models/older.pt` at git e; they had trained 300 updates, 76,800 decisions, 20.0 min wall (seed 7, "
        "`r0/u300.pt`, git f)\n" in md
    )
    assert md.count("- fine-tuned from:") == 1 and md.count("which were fine-tuned from") == 1
    assert "- fine-tunes (`train.init`): 1 of 2 trained on from the weights of an earlier model" in md  # a departure
    assert "- config against member 0's: the same" in md
    assert card["departures"][0] == "ensemble: 1 -> 2 policies (seeds 0, 1)"
    from avgen_common.config import to_dict
    from avgen_policy.tools.ship_model import config_differences

    base_cfg = load_config("av_gen", "cpu")
    other = load_config("av_gen", "cpu", {"imitation": {"arrival_weight": 3.0}, "train": {"seed": 1}})
    assert config_differences(to_dict(base_cfg), to_dict(other)) == ["imitation.arrival_weight: 1.0 -> 3.0"]
    assert config_differences(base_cfg, other) == ["imitation.arrival_weight: 1.0 -> 3.0"]  # configs or their dicts
    # a mix-up weight on an agent without mix-up is listed, and said to do nothing there
    from avgen_policy.tools.ship_model import departures

    wan = departures(load_config("av_wan", "cpu", {"augment": {"alpha": 0.3}}))
    assert "augment.alpha: 1.0 -> 0.3 (no effect: augment.mixup is off)" in wan
    assert "augment.alpha: 1.0 -> 0.3" in departures(load_config("av_gen", "cpu", {"augment": {"alpha": 0.3}}))
    shipped, _ = checkpoint.load(out / "ens.pt")
    assert checkpoint.is_ensemble(shipped) and [p["seed"] for p in shipped["members"]] == [0, 1]
    # members chosen differently: one --selected-by per run, in order, in the command that remakes it
    assert ship_model.main([*base, "--checkpoint", "snap/u50.pt", "--selected-by", "a", "--selected-by", "b"]) == 0
    command = json.loads((out / "ens.json").read_text())["commands"][3]
    assert command.endswith(" --selected-by a --selected-by b")
    # one run twice is not an ensemble; members that see other inputs are refused before anything is written
    dup = ["--name", "dup", "--out", str(out), "--run", str(runs[0]), "--run", str(runs[0])]
    capsys.readouterr()
    assert ship_model.main([*dup, "--checkpoint", "snap/u50.pt", "--selected-by", why]) == 1
    assert "the members would share a checkpoint file" in capsys.readouterr().err
    nav_cfg = load_config("av_nav", "cpu")
    checkpoint.save(runs[1] / "last.pt", checkpoint.model_payload(build_policy(nav_cfg), nav_cfg))
    bad = ["--name", "bad", "--out", str(tmp_path / "bad"), "--run", str(runs[0]), "--run", str(runs[1])]
    assert ship_model.main([*bad, "--checkpoint", "snap/u50.pt", "--checkpoint", "last", "--selected-by", why]) == 1
    assert "one agent kind" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists() and not (out / "dup.json").exists()
    # a fine-tune whose checkpoint does not say what it began from cannot get a card
    lost = {**data, "config": {**data["config"], "train": {**data["config"]["train"], "init": "av_wan"}}}
    checkpoint.save(runs[1] / "snap" / "u50.pt", {**lost, "init": None})
    assert ship_model.main([*base, "--checkpoint", "snap/u50.pt", "--selected-by", why]) == 1
    assert "does not record the weights it began from" in capsys.readouterr().err


def test_shipped_cards_are_ship_models_and_point_to_the_reasons_of_the_presets() -> None:
    """A regenerated card keeps nothing written by hand, so the reasons behind the presets live in
    docs/presets.md and every card points there."""
    from avgen_policy.tools.ship_model import PRESETS_POINTER, SOURCE_MODELS, markdown

    assert (Path(__file__).resolve().parents[3] / "docs" / "presets.md").is_file()
    cards = sorted(SOURCE_MODELS.glob("*.json"))
    assert {c.stem for c in cards} >= {"av_nav", "av_wan", "av_gen"}
    for card in cards:
        md = markdown(json.loads(card.read_text()))
        assert PRESETS_POINTER in md
        assert card.with_suffix(".md").read_text() == md, f"{card.stem}.md differs from ship_model's card"


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--nproc", "0"], "--nproc and --updates must be at least 1"),
        (["--configs", "av_wam"], "unknown config 'av_wam'"),
        (["--configs", "av_wan", "--weights", "/nowhere/run.pt"], "/nowhere/run.pt: checkpoint not found"),
        (["--configs", "av_wan", "--weights", "av_nav"], "an av_nav checkpoint, but an av_wan one is needed"),
        # an ablation without AFSO's projection head cannot start from the shipped AV-GeN's weights
        (["--configs", "av_gen_no_ph", "--weights", "shipped"], "do not fit the av_gen_no_ph network"),
    ],
)
def test_benchmark_rejects_bad_arguments(args: list[str], needle: str) -> None:
    assert_clear_failure(run("benchmark", *args), needle)


def test_benchmark_builds_the_checkpoints_own_heads(tmp_path: Path) -> None:
    """A checkpoint may carry the goal head, which the cpu preset leaves off: --weights times that
    network (and its goal loss) instead of refusing the weights; the shipped av_wan fits as it is."""
    from avgen_policy.tools import benchmark

    assert load_config("av_wan", "cpu").model.goal_head is False
    heads = load_config("av_wan", "cpu", {"model": {"goal_head": True}, "ppo": {"goal_coef": 0.5}})
    path = checkpoint.save(tmp_path / "goal.pt", checkpoint.model_payload(build_policy(heads), heads))
    overrides = benchmark.weights_overrides("av_wan", "cpu", str(path))
    assert overrides == {"model": {"goal_head": True}, "ppo": {"goal_coef": 0.5}}
    cfg = load_config("av_wan", "cpu", overrides)
    assert benchmark.start_weights(build_policy(cfg), cfg, str(path)) == str(path)
    shipped = load_config("av_wan", "cpu", benchmark.weights_overrides("av_wan", "cpu", "shipped"))
    assert benchmark.start_weights(build_policy(shipped), shipped, "shipped").endswith("models/av_wan.pt")


def test_benchmark_times_each_config_with_its_presets_process_count(tmp_path: Path, monkeypatch, capsys) -> None:
    """By default each config runs as its preset trains it (configs that disagree are timed in
    groups); --nproc times them all with one count."""
    from avgen_policy.tools import benchmark

    two = tmp_path / "two_cores.yaml"
    two.write_text("inherits: av_wan\npresets: {cpu: {train: {nproc: 2}}}\n")
    groups = []

    def fake_group(configs, nproc, args, kernel_mode):
        groups.append((configs, nproc, kernel_mode))
        return {name: {"nproc": nproc, "kernels": kernel_mode} for name in configs}

    monkeypatch.setattr(benchmark, "_run_group", fake_group)
    assert benchmark.main(["--configs", "av_wan", str(two), "av_gen", "--kernels", "compiled"]) == 0
    assert groups == [(["av_wan", "av_gen"], 1, "compiled"), ([str(two)], 2, "compiled")]
    out = json.loads(capsys.readouterr().out)
    assert out["av_wan"]["nproc"] == 1 and out[str(two)]["nproc"] == 2 and out["machine"]["cpu"]
    groups.clear()
    assert benchmark.main(["--configs", "av_wan", str(two), "--nproc", "3", "--kernels", "reference"]) == 0
    assert groups == [(["av_wan", str(two)], 3, "reference")]


def test_benchmark_times_the_reference_path_in_the_same_run(monkeypatch, capsys) -> None:
    """By default each group is timed on the compiled kernels and then on the reference path, and
    the row gives both, with the simulation's speed-up and share computed from them."""
    from avgen_policy.tools import benchmark

    modes = []
    sim = {"compiled": 5.0, "reference": 25.0}

    def fake_group(configs, nproc, args, kernel_mode):
        modes.append(kernel_mode)
        process = sim[kernel_mode] + 15.0  # the network's 15 ms are the same on both paths
        return {
            name: {
                "decisions_per_second": round(1000 / process, 1),
                "process_ms_per_decision": process,
                "simulation_ms_per_decision": sim[kernel_mode],
                "breakdown_ms_per_decision": {"ppo_update": 15.0, "other": sim[kernel_mode]},
                "kernels": kernel_mode,
            }
            for name in configs
        }

    monkeypatch.setattr(benchmark, "_run_group", fake_group)
    assert benchmark.main(["--configs", "av_wan"]) == 0
    assert modes == ["compiled", "reference"]
    row = json.loads(capsys.readouterr().out)["av_wan"]
    assert row["kernels"] == "compiled" and row["reference"]["simulation_ms_per_decision"] == 25.0
    assert row["simulation_speedup"] == 5.0 and row["simulation_share"] == 0.25
    assert row["decisions_speedup"] == pytest.approx(40 / 20, abs=0.01)


def test_set_reads_numbers_as_a_user_writes_them():
    from avgen_policy.tools.train import parse_set

    got = parse_set(["ppo.lr=7e-4", "ppo.clip=0.2", "ppo.updates=10", "env.onset_mode=steady", "afso.enabled=false"])
    assert got == {
        "ppo": {"lr": 7e-4, "clip": 0.2, "updates": 10},
        "env": {"onset_mode": "steady"},
        "afso": {"enabled": False},
    }
    assert load_config("av_wan", "cpu", parse_set(["ppo.lr=3e-4"])).ppo.lr == 3e-4


def test_train_refuses_a_folder_another_training_is_writing(tmp_path: Path) -> None:
    # killed below; it must outlive however long train takes to start on a slow machine
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(3600)"])
    try:
        (tmp_path / "run.lock").write_text(f"{other.pid}\n")
        r = run("train", "--config", "av_wan", "--out", str(tmp_path), "--max-updates", "1")
        assert_clear_failure(r, f"in use by another training (pid {other.pid})")
        assert not (tmp_path / "command.txt").exists() and not (tmp_path / "train.csv").exists()
    finally:
        other.kill()
        other.wait()


def test_run_lock_takes_over_a_stale_lock_and_releases_it(tmp_path: Path) -> None:
    from avgen_policy.trainer import RunLock

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    lock = tmp_path / "run" / "run.lock"
    lock.parent.mkdir()
    lock.write_text(f"{gone.pid}\n")  # a training that was killed without cleaning up
    with RunLock(lock.parent):
        assert lock.read_text().split() == [str(os.getpid())]
        with RunLock(lock.parent):  # the same process again (the train tool, then train()): no error
            pass
        assert lock.exists()
    assert not lock.exists()
