"""Turn a finished training run into a shipped model with its model card.

  ros2 run avgen_policy ship_model --run runs/av_gen_cpu_s0 --name av_gen --episodes 200 --nproc 2

Takes the run's best.pt (best SPL on val_unheard; last.pt if validation never improved), keeps
the weights and the config (no optimiser or RNG state: a small file), evaluates it with
``evaluate`` on the first N episodes of test_unheard and test_heard, and writes into the model
folder (default: avgen_policy/models/ of the source tree):
  <name>.pt    weights + config + provenance (loads with torch.load(weights_only=True))
  <name>.json  the model card: config, seed, source run, wall time, decisions, metrics with 95 % CIs
  <name>.md    the same for humans, with the commands that reproduce every number

  ros2 run avgen_policy ship_model --run runs/av_gen_cpu_s0 --name av_gen \
      --checkpoint runs/av_gen_cpu_s0/snapshots/u275.pt \
      --selected-by "best SR on 200 val_unheard episodes among copies every 25 updates"

ships a copy kept by train.keep_every (train validates on few episodes): the
card says how it was chosen, and its logs, curves and plateau test end at that update.

  ros2 run avgen_policy ship_model --name av_gen --episodes 1000 --nproc 2 \
      --run runs/av_gen_s0 --checkpoint runs/av_gen_s0/snapshots/u450.pt \
      --run runs/av_gen_s1 --checkpoint runs/av_gen_s1/snapshots/u450.pt --selected-by "the last copy"

ships a seed ensemble of the runs (avgen_policy.ensemble: one file, the members' log-probabilities
averaged at every decision); the card gives each member's training and the ensemble's evaluation.

  ros2 run avgen_policy ship_model --reevaluate av_gen --episodes 1000 --nproc 2

re-evaluates a shipped model on the first N episodes of each test split and rewrites the
evaluation (and its commands) of its card; the weights and everything else stay as shipped.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shlex
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from avgen_common.config import flat_values, to_dict
from avgen_policy import checkpoint, curves
from avgen_policy.evaluation import outcomes_line
from avgen_policy.stats import format_interval
from avgen_policy.tools import evaluate as evaluate_tool
from avgen_sim import machine
from avgen_sim.cli import tool
from avgen_sim.errors import AvgenError

SOURCE_MODELS = Path(__file__).resolve().parents[1] / "models"
SPLITS = ("test_unheard", "test_heard")
PRESETS_POINTER = (
    "Why the presets are as they are (the reasons and measurements behind each `cpu` setting): "
    "`docs/presets.md` in the repository; what was tried and when: `CHANGELOG.md`."
)


def pick_checkpoint(run: Path, which: str = "best", inside_first: bool = False) -> Path:
    """``best``: best.pt, else last.pt; ``last``: last.pt only; anything else: a checkpoint file
    (a copy of last.pt taken during the run, say), as given or inside the run folder
    (``inside_first``: inside the run folder before as given)."""
    if which not in ("best", "last"):
        for path in (run / which, Path(which)) if inside_first else (Path(which), run / which):
            if path.is_file():
                return path
        raise AvgenError(f"--checkpoint {which}: no such file (nor in {run}); give best, last or a checkpoint file")
    names = ("best.pt", "last.pt") if which == "best" else ("last.pt",)
    for name in names:
        if (run / name).exists():
            return run / name
    raise AvgenError(f"{run}: no {' or '.join(names)} (is this a training run folder?)")


def shipped_payload(data: dict, source: Path) -> dict:
    """Weights, config and provenance only: what inference needs, and where it came from."""
    return {
        "agent": data["agent"],
        "config": data["config"],
        "model": data["model"],
        "provenance": checkpoint.provenance(data, source),
    }


def train_commands(run: Path, name: str, preset: str, seed: int) -> list[str]:
    """The commands that started (and resumed) the run, as the trainer recorded them."""
    recorded = run / "command.txt"
    if recorded.exists():
        return [line for line in recorded.read_text().splitlines() if line.strip()]
    return [f"ros2 run avgen_policy train --config {name} --preset {preset} --seed {seed} --out {run}"]


def all_rows(path: Path, upto: int | None = None) -> list[dict]:
    """The CSV's rows, those of updates after ``upto`` left out (None: all)."""
    rows = list(csv.DictReader(path.read_text().splitlines())) if path.exists() else []
    return [r for r in rows if upto is None or int(r["update"]) <= upto]


def run_log(run: Path, upto: int | None = None) -> curves.RunLog:
    """The run's logs up to update ``upto``: a checkpoint taken mid-run is shown with the training
    that made it, not with what came after."""
    log = curves.load_run(run)
    if upto is None:
        return log
    keep_train = log.train["update"] <= upto
    train = {k: v[keep_train] for k, v in log.train.items()}
    val = {k: v[log.val["update"] <= upto] for k, v in log.val.items()} if "update" in log.val else log.val
    return curves.RunLog(log.name, train, val)


def plateau_key(cfg: dict, updates: int) -> str:
    """The train.csv column whose plateau says whether a run still learns: the label accuracy for a
    run that imitated for all its updates (its training reward is that of rollouts the oracle drives
    with probability beta, and falls as beta does), the training reward otherwise."""
    return "imitation_accuracy" if updates and imitated(cfg, updates) >= updates else "reward"


def last_update(rows: list[dict]) -> int:
    """The last update of the training log the card's figures use (0 for none)."""
    return int(float(rows[-1]["update"])) if rows else 0


def run_plateau(run: Path, upto: int | None = None, key: str = "reward") -> dict | None:
    """The plateau test of column ``key`` of the run's log (None for a folder without training logs)."""
    try:
        return curves.plateau(run_log(run, upto), key)
    except curves.RunLogError:
        return None


def plateau_text(result: dict | None) -> str:
    if result is None:
        return "no training log"
    text = f"{'reached' if result['reached'] else 'not reached'} in windows of {result['window']} updates"
    if result.get("plateau_from_update") is not None:
        minutes = result.get("plateau_from_elapsed_s")
        text += f", from update {result['plateau_from_update']}" + (f" ({minutes / 60:.1f} min)" if minutes else "")
    return f"{text}; {result['why']}"


# Settings that act only while another is on: a card that lists one says when it does nothing.
ONLY_WITH = {"augment.alpha": "augment.mixup", "augment.reverse_prob": "augment.reverse"}


def departures(config) -> list[str]:
    """Every setting in which the shipped config departs from its ``paper`` preset (the thesis'
    sizes and recipe), as ``key: thesis value -> this value``; the run's bookkeeping (``train.*``,
    the name) is left out."""
    from avgen_policy.config import load_config

    try:
        paper = load_config(config.name, "paper")
    except Exception:  # a config file that is gone or changed: the card says so instead of failing
        return ["(the paper preset of this config could not be loaded to compare)"]
    mine = flat_values(config)
    return [
        line + (f" (no effect: {ONLY_WITH[key]} is off)" if key in ONLY_WITH and not mine[ONLY_WITH[key]] else "")
        for line in config_differences(paper, config)
        for key in [line.split(":", 1)[0]]
    ]


def imitated(cfg: dict, updates: int) -> int:
    """How many of the first ``updates`` updates imitated the oracle."""
    return min(int((cfg.get("imitation") or {}).get("updates", 0)), int(updates))


def imitation_text(cfg: dict) -> str:
    im = cfg.get("imitation") or {}
    if not im.get("updates"):
        return "- imitation: none (pure PPO, as the thesis)"
    span = im.get("beta_updates") or im["updates"]
    oracle = "the shortest-path actions" if cfg.get("agent") == "av_nav" else "the geodesic waypoint oracle"
    if im.get("probe_goal"):
        oracle += " that probes a neighbour of the goal before its STOP (`imitation.probe_goal`)"
    every = im["updates"] >= int((cfg.get("ppo") or {}).get("updates", 0))
    return (
        f"- imitation (DAgger on {oracle}, `avgen_policy.imitation`): "
        + ("every update" if every else f"the first {im['updates']} updates")
        + f"; the oracle acts with probability beta, {im['beta_start']:g} -> {im['beta_end']:g} over {span} "
        + ("updates, then held; no PPO updates" if every else "updates; PPO from then on")
    )


def markdown(card: dict) -> str:
    members = card.get("members")
    if members:
        seeds = ", ".join(str(m["provenance"]["seed"]) for m in members)
        lines = [
            f"# Model card: {card['name']}",
            "",
            f"A seed ensemble of {len(members)} {card['agent']} policies trained with the `{card['preset']}` preset of "
            f"`{card['config']['name']}` (seeds {seeds}): at every decision it averages their log-probabilities "
            "and each keeps its own recurrent state (`avgen_policy.ensemble`).",
            "",
            f"- all members together: {sum(lineage_total(m['provenance'], 'decisions') for m in members):,} "
            "decisions, training wall times adding up to "
            f"{sum(lineage_total(m['provenance'], 'wall_time_s') for m in members) / 60:.1f} min "
            "(each member's below, fine-tunes with the training they began from)",
        ]
        for i, m in enumerate(members):
            p = m["provenance"]
            lines += ["", f"## Member {i}: seed {p['seed']}, git {p['git'] or '(unknown)'}", ""]
            lines += member_lines(m, card["training_machine"])
            if i:
                diff = config_differences(members[0]["config"], m["config"])
                lines.append("- config against member 0's: " + ("; ".join(f"`{d}`" for d in diff) or "the same"))
            if m.get("curves"):
                lines.append(f"- learning curves against decisions and wall time: `{m['curves']}`")
        lines += ["", "## Evaluation of the ensemble", ""]
    else:
        p = card["provenance"]
        lines = [
            f"# Model card: {card['name']}",
            "",
            f"{card['agent']} trained with the `{card['preset']}` preset of `{card['config']['name']}`, seed "
            f"{p['seed']}, on this repository at git {p['git'] or '(unknown)'}.",
            "",
            *member_lines(card, card["training_machine"]),
            "",
        ]
    lines += [
        "| split | episodes | SR % | SPL % | SNA % | distance to goal m |",
        "|---|---|---|---|---|---|",
    ]
    for split, m in card["evaluation"].items():
        pct = " | ".join(format_interval(m[key], 100.0) for key in ("sr", "spl", "sna"))
        metres = format_interval(m["distance_to_goal"], 1.0, 2)
        lines.append(f"| {split} | {m['episodes']} | {pct} | {metres} |")
    lines += ["", "95 % intervals: Wilson for SR, bootstrap for the others."]
    if card.get("evaluated_at"):
        lines[-1] += f" Evaluated {card['evaluated_at']} on {card['evaluation_machine']}."
    ended = [(split, m["outcomes"]) for split, m in card["evaluation"].items() if m.get("outcomes")]
    if ended:
        lines += ["", "How the episodes ended:", ""]
        lines += [f"- {split}: {outcomes_line(o).removeprefix('outcomes: ')}" for split, o in ended]
    if card.get("departures"):
        lines += [
            "",
            "Departures from the thesis (the config's `paper` preset -> this model"
            + (", member 0's config" if members else "")
            + "):",
            "",
        ]
        lines += [f"- `{d}`" for d in card["departures"]]
        begun = [m["provenance"]["init"] for m in (members or [card]) if m["provenance"].get("init")]
        if begun:  # the thesis trains from scratch; these runs did not
            lines.append(
                f"- fine-tunes (`train.init`): {len(begun)} of {len(members or [card])} trained on from the weights "
                "of an earlier model, not from random ones (the `fine-tuned from` lines above)"
            )
    lines += ["", PRESETS_POINTER]
    if card.get("curves"):
        lines += ["", f"Learning curves against decisions and wall time: `{card['curves']}`."]
    lines += ["", "Reproduce:", "", "```bash"]
    lines += card["commands"] + ["```", ""]
    return "\n".join(lines)


def config_differences(first, other) -> list[str]:
    """``key: first's value -> other's`` for every setting of two configs (AgentConfig or its
    dict) but the run's bookkeeping (``train.*``, the name)."""
    from avgen_common.config import from_dict
    from avgen_policy.config import AgentConfig

    a, b = (flat_values(c if isinstance(c, AgentConfig) else from_dict(AgentConfig, c)) for c in (first, other))
    return [
        f"{key}: {a[key]!r} -> {b[key]!r}"
        for key in sorted(a)
        if a[key] != b[key] and not key.startswith("train.") and key != "name"
    ]


def lineage_total(provenance: dict, key: str) -> float:
    """``decisions`` or ``wall_time_s`` of a policy with those of the weights it was fine-tuned from."""
    init = (provenance.get("init") or {}).get("provenance") or {}
    return provenance.get(key, 0) + (lineage_total(init, key) if init else 0)


def init_line(provenance: dict) -> list[str]:
    """A fine-tune's origin (``train.init``): which weights it began from and how they were
    trained, then the weights those began from, to the run that started from random ones."""
    lines, init, lead = [], provenance.get("init"), "- fine-tuned from"
    while init:
        src = init.get("provenance") or {}
        trained = (
            f"; they had trained {src['update']} updates, {src['decisions']:,} decisions, "
            f"{src['wall_time_s'] / 60:.1f} min wall (seed {src['seed']}, `{src['source']}`, git {src['git'] or '?'})"
            if src
            else ""
        )
        lines.append(f"{lead}: member {init['member']} of `{init['path']}` at git {init['git'] or '?'}{trained}")
        init, lead = src.get("init"), "  - which were fine-tuned from"
    return lines


def member_lines(card: dict, training_machine: str) -> list[str]:
    """The lines of one trained policy: its training, checkpoint, validation, plateau and recipe."""
    p, cfg = card["provenance"], card["config"]
    return [
        *init_line(p),
        f"- training: {p['update']} updates ({imitated(cfg, p['update'])} of them imitation), {p['decisions']:,} "
        f"decisions, {p['episodes']:,} episodes"
        + (f" (of {p.get('episodes_of', 'process 0')})" if p.get("processes", 1) > 1 else "")
        + ", "
        f"{p['wall_time_s'] / 60:.1f} min wall ({training_machine})",
        f"- checkpoint: update {p['update']} of `{p['source']}` ("
        + (p.get("selected_by") or f"best SPL on val_unheard: {p['best_val_spl']:.3f}")
        + ")"
        + (f"; the logs below end at update {p['update']}" if card.get("logs_upto") else ""),
        "- validation during training (val_unheard; update: SR / SPL / distance to goal m): "
        + (
            ", ".join(
                f"{r['update']}: {float(r['sr']):.2f} / {float(r['spl']):.2f} / {float(r['distance_to_goal']):.2f}"
                for r in card.get("validation", [])
            )
            or "none"
        ),
        (
            "- plateau test of the label accuracy on new rollouts (`learning_curves --key imitation_accuracy`; "
            "the training reward is that of rollouts the oracle drives with probability beta): "
            if (card.get("plateau") or {}).get("key") == "imitation_accuracy"
            else "- plateau test of the training reward (`learning_curves`): "
        )
        + plateau_text(card.get("plateau"))
        + (
            " (while imitating, the training reward is that of rollouts the oracle drives with probability beta: "
            "it falls as beta does, so this test says little about learning there)"
            if imitated(cfg, p["update"]) and (card.get("plateau") or {}).get("key") != "imitation_accuracy"
            else ""
        )
        + (f" (the reward of the episodes of {p.get('metrics_of', 'process 0')})" if p.get("processes", 1) > 1 else ""),
        f"- network: hidden {cfg['model']['hidden']}, map {cfg['model']['map_size']} x {cfg['model']['map_size']}; "
        f"AFSO {'on' if cfg['afso']['enabled'] else 'off'}, mix-up {'on' if cfg['augment']['mixup'] else 'off'}, "
        f"reverse {'on' if cfg['augment']['reverse'] else 'off'}",
        f"- reward: success {cfg['env']['success_reward']}, {cfg['env']['distance_reward_scale']} per metre, slack "
        f"{cfg['env']['slack_reward']}, wrong STOP {cfg['env']['wrong_stop_reward']} - "
        f"{cfg['env']['wrong_stop_distance_scale']} per metre left",
        imitation_text(cfg),
        f"- PPO: {cfg['ppo']['num_envs']} envs x {cfg['ppo']['num_steps']} steps per update and process, "
        f"{p.get('processes', 1)} process(es) (DD-PPO), "
        f"{cfg['ppo']['epochs']} epochs x {cfg['ppo']['minibatches']} minibatches, lr {cfg['ppo']['lr']:g} and "
        f"clip {cfg['ppo']['clip']:g} (linear decay over {cfg['ppo']['updates']} updates"
        f"{', floor ' + format(cfg['ppo'].get('lr_floor', 0.0), 'g') if cfg['ppo'].get('lr_floor') else ''}), entropy "
        f"{cfg['ppo']['entropy_coef']:g}, GAE gamma {cfg['ppo']['gamma']:g} and lambda {cfg['ppo']['gae_lambda']:g}",
    ]


def draw_curves(run: Path, out: Path, upto: int | None = None) -> str | None:
    """Learning curves PNG beside the card: against decisions (left) and wall time (right)."""
    try:
        log = run_log(run, upto)
    except curves.RunLogError:
        return None
    curves.draw([log], out.with_name(out.stem + "_decisions.png"), x_axis="decisions")
    curves.draw([log], out.with_name(out.stem + "_minutes.png"), x_axis="minutes")
    return f"{out.stem}_decisions.png, {out.stem}_minutes.png"


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_policy ship_model",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--run",
        type=Path,
        action="append",
        help="training run folder (holds best.pt / last.pt); repeat it to ship a seed ensemble of the runs",
    )
    p.add_argument("--name", help="model name, e.g. av_gen")
    p.add_argument(
        "--reevaluate",
        metavar="NAME",
        help="re-evaluate the shipped model NAME on --episodes of each test split and rewrite its card's "
        "evaluation (nothing else changes; no --run or --name)",
    )
    p.add_argument("--episodes", type=int, default=200, help="first N episodes of each test split (default 200)")
    p.add_argument("--nproc", type=int, default=1, help="evaluation processes")
    p.add_argument(
        "--checkpoint",
        action="append",
        metavar="best|last|FILE",
        help="ship best.pt (best on val_unheard; the default, last.pt when there is none), last.pt, or a "
        "checkpoint file taken during the run (its card's logs and curves then end at its update); one per --run, "
        "or one for all",
    )
    p.add_argument(
        "--selected-by",
        action="append",
        metavar="TEXT",
        help="how the checkpoint was chosen, for the card (e.g. 'best SR on the first 200 val_unheard episodes "
        "among copies every 25 updates'); needed with a checkpoint FILE; one per --run, or one for all",
    )
    p.add_argument(
        "--act-temperature",
        type=float,
        metavar="T",
        help="how the shipped AV-WaN / AV-GeN picks its waypoints (model.act_temperature, in the model "
        "file): 0 the argmax, T > 0 samples softmax(logits / T); choose it on val_unheard (evaluate "
        "--temperature). Default: as trained (the argmax)",
    )
    p.add_argument(
        "--act-stop-offset",
        type=float,
        metavar="B",
        help="added to the shipped AV-WaN / AV-GeN's STOP logit when it acts (model.act_stop_offset, in the "
        "model file): below 0 it needs more certainty to STOP; choose it on val_unheard (evaluate "
        "--stop-offset). Default: as trained (0)",
    )
    p.add_argument("--out", type=Path, default=SOURCE_MODELS, help=f"model folder (default {SOURCE_MODELS})")
    args = p.parse_args(argv)
    t = args.act_temperature
    if t is not None and not t >= 0.0:
        raise AvgenError(f"--act-temperature must be 0 (the argmax) or positive, got {t}")
    b = args.act_stop_offset
    if b is not None and not math.isfinite(b):
        raise AvgenError(f"--act-stop-offset must be a finite number, got {b}")
    if args.reevaluate:
        if args.run or args.name or t is not None or b is not None:
            raise AvgenError(
                "--reevaluate takes the shipped model's name alone (no --run, --name, --act-temperature or "
                "--act-stop-offset: ship again to change how it acts)"
            )
        return reevaluate(args.reevaluate, args.out, args.episodes, args.nproc)
    if not args.run or args.name is None:
        raise AvgenError("ship_model needs --run and --name (or --reevaluate NAME)")
    if not args.name.isidentifier():
        raise AvgenError(f"--name must be a plain identifier such as av_gen, got {args.name!r}")
    runs, specs, reasons = args.run, args.checkpoint or ["best"], args.selected_by or []
    if len(specs) == 1 and len(runs) > 1:
        specs = specs * len(runs)
    if len(specs) != len(runs):
        raise AvgenError(f"{len(runs)} --run but {len(specs)} --checkpoint: give one per run, or one for all")
    if len(reasons) == 1:
        reasons = reasons * len(runs)
    if reasons and len(reasons) != len(runs):
        raise AvgenError(f"{len(runs)} --run but {len(reasons)} --selected-by: give one per run, or one for all")
    raw_reasons = reasons
    reasons = [r.strip() for r in reasons] or [""] * len(runs)
    for spec, reason in zip(specs, reasons, strict=True):
        if spec not in ("best", "last") and not reason:
            raise AvgenError("a checkpoint FILE needs --selected-by: the card must say how it was chosen")
    ensemble = len(runs) > 1
    # one FILE for every run names a file inside each run (snapshots/u450.pt), not one file for all
    sources = [pick_checkpoint(run, spec, inside_first=ensemble) for run, spec in zip(runs, specs, strict=True)]
    if len({src.resolve() for src in sources}) < len(sources):
        raise AvgenError(
            "the members would share a checkpoint file ("
            + ", ".join(str(src) for src in sources)
            + "): give each --run its own training run"
        )
    loaded = [checkpoint.load(src) for src in sources]
    for (data, config), src in zip(loaded, sources, strict=True):
        if checkpoint.is_ensemble(data):
            raise AvgenError(f"{src}: already an ensemble; ship from its members' runs instead")
        if config.train.init and not data.get("init"):  # a card must say what a fine-tune began from
            raise AvgenError(
                f"{src}: a fine-tune (train.init {config.train.init}) whose checkpoint does not record the "
                "weights it began from (written before train.init was recorded): train it again"
            )
    shipped = None
    if ensemble:  # refuse members that do not fit together before writing anything
        try:
            shipped = checkpoint.ensemble_payload([d for d, _ in loaded], sources)
        except checkpoint.CheckpointError as exc:
            raise AvgenError(str(exc)) from None
    args.out.mkdir(parents=True, exist_ok=True)
    members, payloads, configs = [], [], []
    for i, (run, spec, reason) in enumerate(zip(runs, specs, reasons, strict=True)):
        png = args.out / (f"{args.name}_m{i}_learning_curves.png" if ensemble else f"{args.name}_learning_curves.png")
        fields, payload, config = member_card(run, sources[i], loaded[i], spec, reason, png)
        members.append(fields)
        payloads.append(payload)
        configs.append(config)
    if shipped is not None:
        shipped["members"] = [p["provenance"] for p in payloads]
    else:
        shipped = payloads[0]
    # how the shipped waypoint agent acts, written into every config of the file
    for flag, key, value in (("--act-temperature", "act_temperature", t), ("--act-stop-offset", "act_stop_offset", b)):
        if value is None:
            continue
        if configs[0].agent == "av_nav":
            raise AvgenError(f"{flag} is for AV-WaN / AV-GeN (AV-NAV samples at 1)")
        for c in [shipped["config"], *shipped.get("member_configs", [])]:
            c.setdefault("model", {})[key] = float(value)
        configs = [replace(c, model=replace(c.model, **{key: float(value)})) for c in configs]
    config = configs[0]
    model_path = checkpoint.save(args.out / f"{args.name}.pt", shipped)
    evaluation = evaluate_splits(model_path, args.episodes, args.nproc)
    preset = preset_of(config)
    if ensemble:
        # one --selected-by when every member was chosen alike, else one per run, in order
        said = ([reasons[0]] if reasons[0] else []) if len(set(reasons)) == 1 else reasons
        ship_command = (
            f"ros2 run avgen_policy ship_model --name {args.name} --episodes {args.episodes}"
            + "".join(
                f" --run {run}" + (f" --checkpoint {spec}" if spec != "best" else "")
                for run, spec in zip(runs, specs, strict=True)
            )
            + "".join(f" --selected-by {shlex.quote(r)}" for r in said)
            + (f" --act-temperature {t:g}" if t is not None else "")
            + (f" --act-stop-offset {b:g}" if b is not None else "")
        )
    else:  # as one run's card always said it
        ship_command = (
            f"ros2 run avgen_policy ship_model --run {runs[0]} --name {args.name} --episodes {args.episodes}"
            + (f" --checkpoint {specs[0]}" if specs[0] != "best" else "")
            + (f" --selected-by {shlex.quote(raw_reasons[0])}" if raw_reasons else "")
            + (f" --act-temperature {t:g}" if t is not None else "")
            + (f" --act-stop-offset {b:g}" if b is not None else "")
        )
    commands = [
        # what made the weights the fine-tunes began from (once, however many share it), then the runs
        *dict.fromkeys(c for m in members for c in m.get("init_commands", [])),
        *(c for m in members for c in m["train_commands"]),
        ship_command,
        *evaluate_commands(args.name, args.episodes),
    ]
    machine_text = f"{machine.cpu_model()}, {os.cpu_count()} cores, no GPU (the machine that shipped it)"
    head = {"name": args.name, "agent": config.agent, "preset": preset, "file": model_path.name}
    shipped_at = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    if ensemble:
        seeds = ", ".join(str(m["provenance"]["seed"]) for m in members)
        card = {
            **head,
            "training_machine": machine_text,
            "members": [{k: v for k, v in m.items() if k != "train_commands"} for m in members],
            "evaluation": evaluation,
            "config": to_dict(config),
            "departures": [f"ensemble: 1 -> {len(members)} policies (seeds {seeds})", *departures(config)],
            "commands": commands,
            "shipped_at": shipped_at,
        }
    else:  # the keys in the order one run's card always had
        m = members[0]
        card = {
            **head,
            "provenance": m["provenance"],
            "training_machine": machine_text,
            **{k: m[k] for k in ("curves", "logs_upto", "last_train_row", "last_val_row", "validation", "plateau")},
            "evaluation": evaluation,
            "config": to_dict(config),  # the member's, with --act-temperature where given
            "departures": departures(config),
            "commands": commands,
            "shipped_at": shipped_at,
        }
    (args.out / f"{args.name}.json").write_text(json.dumps(card, indent=1) + "\n")
    (args.out / f"{args.name}.md").write_text(markdown(card))
    print(markdown(card))
    print(f"wrote {model_path}, {args.out / f'{args.name}.json'}, {args.out / f'{args.name}.md'}")
    return 0


def preset_of(config) -> str:
    return "cpu" if config.model.hidden <= 128 else "paper"


def member_card(
    run: Path, source: Path, loaded: tuple, spec: str, selected_by: str, png: Path
) -> tuple[dict, dict, object]:
    """(the card's fields of one trained policy, its shipped payload, its config)."""
    chosen = spec not in ("best", "last")
    data, config = loaded
    payload = shipped_payload(data, source)
    if selected_by:
        payload["provenance"]["selected_by"] = selected_by
    upto = payload["provenance"]["update"] if chosen else None
    rows = all_rows(run / "train.csv", upto)
    fields = {
        "run": str(run),
        "provenance": payload["provenance"],
        "curves": draw_curves(run, png, upto),
        "logs_upto": upto,
        "last_train_row": rows[-1] if rows else {},
        "last_val_row": (all_rows(run / "val.csv", upto) or [{}])[-1],
        "validation": all_rows(run / "val.csv", upto),
        "plateau": run_plateau(run, upto, plateau_key(to_dict(config), last_update(rows))),
        "config": to_dict(config),
        "departures": departures(config),
        # a fine-tune's weights began from a shipped model: the commands of its card made them
        "init_commands": list((payload["provenance"].get("init") or {}).get("commands") or []),
        "train_commands": train_commands(run, config.name, preset_of(config), payload["provenance"]["seed"]),
    }
    return fields, payload, config


def evaluate_splits(model_path: Path, episodes: int, nproc: int) -> dict:
    """The model's metrics with 95 % CIs on the first ``episodes`` of each test split."""
    evaluation = {}
    with tempfile.TemporaryDirectory() as tmp:
        for split in SPLITS:
            out = Path(tmp) / f"{split}.json"
            argv = ["--checkpoint", str(model_path), "--split", split, "--episodes", str(episodes)]
            rc = evaluate_tool.main([*argv, "--nproc", str(nproc), "--json", str(out)])
            if rc:
                raise AvgenError(f"evaluating {model_path} on {split} failed (exit {rc})")
            result = json.loads(out.read_text())
            keep = ("episodes", "sr", "spl", "sna", "soft_spl", "distance_to_goal", "wall_s", "outcomes")
            evaluation[split] = {k: result[k] for k in keep if k in result}
    return evaluation


def evaluate_commands(name: str, episodes: int) -> list[str]:
    return [
        f"ros2 run avgen_policy evaluate --checkpoint {name} --split {s} --episodes {episodes} "
        f"--json results/{name}_{s}.json"
        for s in SPLITS
    ]


def reevaluate(name: str, folder: Path, episodes: int, nproc: int) -> int:
    """Rewrite shipped model ``name``'s evaluation (and the commands that give it) in its card."""
    card_path = folder / f"{name}.json"
    model_path = folder / f"{name}.pt"
    if not card_path.exists() or not model_path.exists():
        shipped = sorted(p.stem for p in folder.glob("*.pt"))
        raise AvgenError(f"no shipped model '{name}' in {folder} (there: {', '.join(shipped) or 'none'})")
    card = json.loads(card_path.read_text())
    card["evaluation"] = evaluate_splits(model_path, episodes, nproc)
    kept = [c for c in card["commands"] if " evaluate " not in c and "--reevaluate" not in c]
    card["commands"] = [
        *kept,
        f"ros2 run avgen_policy ship_model --reevaluate {name} --episodes {episodes}",
        *evaluate_commands(name, episodes),
    ]
    card["evaluated_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    card["evaluation_machine"] = f"{machine.cpu_model()}, {os.cpu_count()} cores"
    card_path.write_text(json.dumps(card, indent=1) + "\n")
    (folder / f"{name}.md").write_text(markdown(card))
    print(markdown(card))
    print(f"rewrote the evaluation of {card_path} and {folder / f'{name}.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
