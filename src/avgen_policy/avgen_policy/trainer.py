"""Training: rollouts in the simulator, PPO (+ AFSO) updates, logs, validation, checkpoints.

Outputs in the run folder: ``train.csv`` (one row per update), ``val.csv`` (one row per
validation on val_unheard), TensorBoard events under ``tb/``, ``last.pt`` (every
``checkpoint_every`` updates and at the end, atomically) and ``best.pt`` (best validation by
:func:`val_score`: SPL, then SR, then the smaller distance to goal).
``--resume`` restores the model, optimiser, schedules, every RNG and the counters from
``last.pt`` and continues; the environments start fresh episodes. Rows that a killed run logged
after its last checkpoint are dropped from both CSVs, since the resumed run does those updates
again; TensorBoard is told to purge its events after the checkpoint's step (``purge_step``) for
the same reason. A resumed run keeps the CSV columns it was started with. Checkpoints and the
CSVs' rewrites are written to a temporary file, fsynced and renamed, rows are fsynced as they are
appended; a resume drops a row torn by a kill and the temporary files a kill left. What is not
restored: the episodes in progress, the GRU states and DAgger's replay of earlier rollouts, so a
resumed run follows the same schedule as an uninterrupted one but not its exact trajectories.
A resume needs the run's own config, except that it may raise the budget (:data:`BUDGET_KEYS`):
a finished run goes on for longer, its schedules spanning the new ``ppo.updates`` from there on.
``train.keep_every`` keeps copies of ``last.pt`` in ``snapshots/`` to choose the shipped model among;
a resume may change it (:data:`FREE_KEYS`).

``--nproc N`` runs N processes of decentralised data-parallel PPO (DD-PPO): each process steps
its own environments, gradients are averaged by DistributedDataParallel over
``torch.distributed`` (gloo on CPU, NCCL on GPUs); process 0 logs, validates and checkpoints.
Every process's RNG states are checkpointed (a resume used to give every process process 0's
streams: the same episodes and actions twice), and the spawned processes die with the ``train``
that started them (SIGKILLed, it used to leave them training on, alone).
Started by torchrun instead (:func:`run_under_torchrun`), every process joins torchrun's group:
the same run across machines (docs/training_at_scale.md).
"""

from __future__ import annotations

import csv
import ctypes
import datetime
import io
import logging
import os
import random
import signal
import socket
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from tqdm import tqdm

from avgen_common.config import flat_values
from avgen_policy import checkpoint
from avgen_policy.agent import Agent, to_tensors
from avgen_policy.builders import build_env, build_library, build_policy, training_sampler
from avgen_policy.config import AgentConfig
from avgen_policy.devices import backend_for, local_rank, resolve_device, torchrun_world
from avgen_policy.evaluation import evaluate
from avgen_policy.imitation import mix_actions
from avgen_policy.ppo import PPO, Rollout
from avgen_sim import kernels
from avgen_sim.episodes import load_split
from avgen_sim.errors import AvgenError

TRAIN_FIELDS = [
    "update",
    "decisions",
    "elapsed_s",
    "decisions_per_s",
    "episodes",
    "reward",
    "spl",
    "sr",
    "sna",
    "policy_loss",
    "value_loss",
    "entropy",
    "afso_loss",
    "approx_kl",
    "clip_fraction",
    "lr",
    "stop_prob",
    "distance_to_goal",
    "imitation_accuracy",
    "replay_accuracy",
    "beta",
    "goal_loss",
    "goal_bearing_error",
    "explained_variance",  # of the returns by the values over the update's batch (process 0's), as CleanRL
]
VAL_FIELDS = ["update", "decisions", "elapsed_s", "episodes", "spl", "sr", "sna", "distance_to_goal"]


def val_score(val: dict) -> tuple[float, float, float]:
    """How validations are ranked for ``best.pt``: SPL, ties broken by SR, then by the smaller
    distance to goal. Early in a run every SPL is often 0, and the first validation would
    otherwise stay "best" however much closer to the goals later ones end."""
    return (float(val["spl"]), float(val["success"]), -float(val["distance_to_goal"]))


class Trainer:
    def __init__(
        self,
        config: AgentConfig,
        out_dir: str | Path,
        seed: int | None = None,
        resume: bool = False,
        rank: int = 0,
        world: int = 1,
        progress: bool = True,
        max_updates: int | None = None,
        episodes: list | None = None,
    ) -> None:
        self.config = config
        self.out = Path(out_dir)
        self.rank, self.world = rank, world
        self.seed = config.train.seed if seed is None else seed
        self.progress = progress and rank == 0
        self.progress_label = f"train {config.name}"  # the bar's description (the benchmark names its phases)
        self.max_updates = max_updates
        torch.set_num_threads(config.train.threads)
        kernels.select(None if config.train.kernels == "auto" else config.train.kernels)  # auto: AVGEN_KERNELS
        worker_seed = self.seed + 1000 * rank
        random.seed(worker_seed)
        np.random.seed(worker_seed)
        torch.manual_seed(self.seed)  # the same initial weights in every process
        self.library = build_library(config)
        self.sampler = training_sampler(config, self.library, worker_seed)
        # ``episodes``: a fixed list to cycle through instead of sampled ones (smoke tests, studies)
        self.env = build_env(config, self.library, episodes or self.sampler, config.ppo.num_envs, seed=worker_seed)
        self.device = resolve_device(config.train.device)
        self.policy = build_policy(config)
        self.init_source: dict | None = None  # where a fine-tune's first weights came from (train.init)
        if config.train.init and not resume:  # a fine-tune; a resume loads its own last.pt below
            self.init_source = checkpoint.init_weights(self.policy, config)
        self.policy = self.policy.to(self.device)
        self.ppo = PPO(
            self.policy, config.ppo, config.afso, seed=worker_seed, arrival_weight=config.imitation.arrival_weight
        )
        self.agent = Agent(self.policy, config.ppo.num_envs, deterministic=False, seed=worker_seed)
        self.mix_rng = np.random.default_rng(worker_seed + 29)  # DAgger's oracle-or-policy draws
        self.replay: deque[Rollout] = deque(maxlen=max(1, config.imitation.replay))  # earlier labelled rollouts
        self.decisions = 0
        self.elapsed = 0.0
        self.best_spl = -1.0
        self.best_score: tuple[float, float, float] | None = None
        self.validate_at_end = True  # the benchmark times updates only
        self.episodes_done = 0
        self.recent: deque[dict] = deque(maxlen=50)
        self._tb_purge_step: int | None = None
        if resume:
            self._resume()
        elif rank == 0 and (self.out / "last.pt").exists():
            raise checkpoint.CheckpointError(
                f"{self.out} already holds a run (last.pt); use --resume to continue it or choose another --out"
            )

    # -- checkpoints ----------------------------------------------------------------------------
    def _payload(self, ranks_rng: list[dict] | None = None) -> dict:
        return {
            **checkpoint.model_payload(self.policy, self.config),
            "optimizer": self.ppo.optimizer.state_dict(),
            "update": self.ppo.update_count,
            "decisions": self.decisions,
            "elapsed_s": self.elapsed,
            "best_spl": self.best_spl,
            "best_score": list(self.best_score) if self.best_score is not None else None,
            "episodes": self.episodes_done,
            "episodes_of": "all processes",  # checkpoints before this key counted process 0's episodes only
            "metrics_of": "all processes",  # train.csv's reward, SR and SPL: before this key, process 0's episodes
            "seed": self.seed,
            "git": checkpoint.git_revision(),
            "init": self.init_source,
            **self._rng_states(),  # process 0's: what a one-process run resumes (and checkpoints before ranks_rng)
            "ranks_rng": ranks_rng,  # every process's (DD-PPO), in rank order; None with one process
            "recent": list(self.recent),  # the episodes train.csv's means are over: a resumed row goes on from them
        }

    def _rng_states(self) -> dict:
        """This process's random streams, as plain data."""
        aug = getattr(self.env.audio, "augmenter", None)
        return {
            "rng": checkpoint.rng_state(),
            "sampler_rng": self.sampler.rng.bit_generator.state,
            "augment_rng": aug.rng.bit_generator.state if aug is not None else None,
            "ppo_generator": self.ppo.generator.get_state(),
            "agent_generator": self.agent.generator.get_state(),
            "mix_rng": self.mix_rng.bit_generator.state,
        }

    def _set_rng_states(self, data: dict) -> None:
        checkpoint.set_rng_state(data["rng"])
        self.sampler.rng.bit_generator.state = data["sampler_rng"]
        aug = getattr(self.env.audio, "augmenter", None)
        if aug is not None and data.get("augment_rng") is not None:
            aug.rng.bit_generator.state = data["augment_rng"]
        self.ppo.generator.set_state(data["ppo_generator"])
        self.agent.generator.set_state(data["agent_generator"])
        if data.get("mix_rng") is not None:
            self.mix_rng.bit_generator.state = data["mix_rng"]

    def _gather_rng_states(self) -> list[dict] | None:
        """Every process's streams on process 0 (a collective: every process calls it at the same
        checkpoint); None with one process and on the other processes."""
        if self.world == 1:
            return None
        gathered: list | None = [None] * self.world if self.rank == 0 else None
        dist.gather_object(self._rng_states(), gathered, dst=0)
        return gathered

    def _resume(self) -> None:
        path = self.out / "last.pt"
        data, config = checkpoint.load(path, expect_agent=self.config.agent)
        check_same_config(path, config, self.config, int(data["update"]))
        self.policy.load_state_dict(data["model"])
        self.ppo.optimizer.load_state_dict(data["optimizer"])
        self.ppo.update_count = int(data["update"])
        self.decisions, self.elapsed = int(data["decisions"]), float(data["elapsed_s"])
        self.best_spl, self.episodes_done = float(data["best_spl"]), int(data["episodes"])
        score = data.get("best_score")
        self.best_score = tuple(float(v) for v in score) if score is not None else None
        ranks = data.get("ranks_rng")
        if ranks is not None and len(ranks) == self.world:
            self._set_rng_states(ranks[self.rank])
        elif self.rank == 0:  # one process, or a checkpoint from before per-process streams
            self._set_rng_states(data)
        # else: another process of an older DD-PPO checkpoint keeps its own seeded streams
        self.recent.extend(data.get("recent") or [])
        self.init_source = data.get("init")
        if self.rank == 0:
            remove_temporary_files(self.out)
            for name in ("train.csv", "val.csv"):
                drop_rows_after(self.out / name, self.ppo.update_count)
        # TensorBoard's step is the decision count: what a killed run logged after last.pt is hidden
        self._tb_purge_step = self.decisions + 1

    def save(self, name: str = "last.pt", ranks_rng: list[dict] | None = None, keep: bool = False) -> Path:
        """Write checkpoint ``name``; with ``keep`` also its copy snapshots/u<update>.pt."""
        payload = self._payload(ranks_rng)
        path = checkpoint.save(self.out / name, payload)
        if keep:
            (self.out / "snapshots").mkdir(exist_ok=True)
            checkpoint.save(self.out / "snapshots" / f"u{self.ppo.update_count}.pt", payload)
        return path

    # -- logging --------------------------------------------------------------------------------
    def _csv(self, name: str, fields: list[str], row: dict) -> None:
        """Append a row; a resumed run keeps the columns its file was started with (a run begun
        before a column was added goes on without it instead of misaligning the rows)."""
        path = self.out / name
        new = not path.exists()
        if not new:
            with path.open(newline="") as f:
                fields = next(csv.reader(f), fields) or fields
        text = io.StringIO()
        w = csv.DictWriter(text, fieldnames=fields, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow(row)
        try:  # one write, synced: a kill tears at most this row, which a resume drops
            with path.open("a", newline="") as f:
                f.write(text.getvalue())
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            raise checkpoint.CheckpointError(f"cannot write log {path}: {exc.strerror or exc}") from None

    def validate(self) -> dict:
        """Means over the ``val_episodes`` first episodes of ``val_unheard``. With DD-PPO every
        process runs its share (every world-th episode; the policy is the same on every process)
        and the rows are gathered: the same episodes, about 25-40 s instead of 58 s for 50 av_wan
        episodes on 2 processes, where process 1 used to wait for process 0's whole validation."""
        rows = validation_rows(self, self.rank, self.world)
        if self.world > 1:
            rows = gather_episodes(rows, self.world)
        return {k: float(np.mean([r[k] for r in rows])) for k in ("spl", "success", "sna", "distance_to_goal")}

    # -- the loop -------------------------------------------------------------------------------
    def run(self) -> dict:
        """Train until ``ppo.updates`` (or ``max_updates``, or the time budget): per update,
        collect a rollout, update, then on process 0 log, validate and checkpoint. Returns the
        last train.csv row (empty on the other processes)."""
        cfg = self.config
        T, E = cfg.ppo.num_steps, cfg.ppo.num_envs
        rollout = Rollout(T, E, cfg.model.hidden)
        writer = self._open_writer()
        obs = self.env.reset()
        masks = np.zeros(E, dtype=np.float32)
        episode_reward = np.zeros(E)
        total = cfg.ppo.updates if self.max_updates is None else min(cfg.ppo.updates, self.max_updates)
        bar = tqdm(
            total=total,
            initial=self.ppo.update_count,
            desc=self.progress_label,
            disable=not self.progress,
            unit="upd",
            dynamic_ncols=True,
        )
        start = time.monotonic() - self.elapsed
        last_stats: dict = {}
        try:
            while self.ppo.update_count < total:
                t0 = time.monotonic()
                imitate = cfg.imitation.active(self.ppo.update_count)
                beta = cfg.imitation.beta(self.ppo.update_count) if imitate else 0.0
                obs, masks = self._collect(rollout, obs, masks, episode_reward, imitate, beta)
                stats = self._update(rollout, imitate, beta)
                self.decisions += T * E * self.world
                self.elapsed = time.monotonic() - start
                rate = T * E * self.world / max(time.monotonic() - t0, 1e-9)
                out_of_time = self._out_of_time()
                n = self.ppo.update_count
                validating = n % cfg.train.val_every == 0 or (n == total and self.validate_at_end) or out_of_time
                keeping = cfg.train.keep_every > 0 and n % cfg.train.keep_every == 0
                saving = n % cfg.train.checkpoint_every == 0 or n == total or out_of_time or keeping
                if self.rank != 0:
                    if validating:
                        self.validate()  # this process's share; process 0 logs the gathered means
                    if saving:
                        self._gather_rng_states()
                    if out_of_time:
                        break
                    continue
                last_stats = self._log(writer, bar, stats, rate, imitate, beta)
                if validating:
                    self._validate_and_log(writer)
                if saving:
                    self.save(ranks_rng=self._gather_rng_states(), keep=keeping)
                if out_of_time:
                    bar.write(f"time budget of {cfg.train.max_minutes} min spent after {n} updates: stopping")
                    break
        finally:  # also when a write fails: the bar ends before the error is printed
            bar.close()
            if writer is not None:
                writer.close()
        return last_stats

    def _open_writer(self):
        """Process 0's TensorBoard writer (None elsewhere); a resumed run purges the events a
        killed run logged after its checkpoint."""
        if self.rank != 0:
            return None
        self.out.mkdir(parents=True, exist_ok=True)
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(self.out / "tb"), purge_step=self._tb_purge_step)
        self._tb_purge_step = None  # once: a second run() of this trainer continues its own events
        return writer

    def _collect(
        self,
        rollout: Rollout,
        obs: dict[str, np.ndarray],
        masks: np.ndarray,
        episode_reward: np.ndarray,
        imitate: bool,
        beta: float,
    ) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Step the environments for one rollout (with DAgger, the oracle acts with probability
        ``beta``), record the episodes that ended (every process's) and bootstrap the last value.
        ``episode_reward`` (per env) is updated in place. Returns the last observation and masks."""
        T = rollout.T
        rollout.start(obs, self.agent.state, masks)
        ended: list[dict] = []
        if not imitate and getattr(self.env, "oracle_labels", False):
            self.env.oracle_labels = False  # PPO from here on: no labels to compute per decision
        for _ in range(T):
            actions, log_probs, values = self.agent.act(obs)
            if imitate:  # DAgger: the oracle acts with probability beta
                actions, _ = mix_actions(actions, obs["oracle"], beta, self.mix_rng)
            obs, reward, done, info = self.env.step(actions)
            rollout.add(actions, log_probs, values, reward, done, obs)
            self.agent.episode_ended(done)
            episode_reward += reward
            for e, m in info.get("metrics", {}).items():
                ended.append({**m, "reward": float(episode_reward[e])})
                episode_reward[e] = 0.0
        if self.world > 1:  # decisions count every process, so do episodes and their metrics
            ended = gather_episodes(ended, self.world)
        self.recent.extend(ended)
        self.episodes_done += len(ended)
        masks = rollout.masks[T].copy()
        with torch.no_grad():
            _, last_values, _, _ = self.policy(to_tensors(obs, self.device), self.agent.state, self.agent.masks)
        rollout.values[T] = last_values.cpu().numpy()
        return obs, masks

    def _update(self, rollout: Rollout, imitate: bool, beta: float) -> dict:
        """The PPO (or imitation) update on the rollout, then DAgger's replay of earlier labelled
        rollouts; the update's statistics."""
        stats = self.ppo.update(rollout, imitate=imitate)
        stats["beta"] = beta
        if imitate and self.config.imitation.replay:
            replayed = [self.ppo.update(r, replay=True)["imitation_accuracy"] for r in self.replay]
            stats["replay_accuracy"] = float(np.mean(replayed)) if replayed else float("nan")
            self.replay.append(rollout.copy())
        return stats

    def _out_of_time(self) -> bool:
        """Whether the time budget (``train.max_minutes``) is spent; with DD-PPO, on any process,
        so that every process stops after the same update (or one waits for the others forever)."""
        cfg = self.config
        out_of_time = cfg.train.max_minutes > 0 and self.elapsed > 60 * cfg.train.max_minutes
        if self.world > 1:
            flag = torch.tensor([int(out_of_time)], device=self.device)
            dist.all_reduce(flag, op=dist.ReduceOp.MAX)
            out_of_time = bool(flag.item())
        return out_of_time

    def _log(self, writer, bar: tqdm, stats: dict, rate: float, imitate: bool, beta: float) -> dict:
        """Process 0: the train.csv row of this update (means over the last 50 episodes, the
        update's statistics), its TensorBoard scalars and the progress bar. Returns the row."""
        recent = list(self.recent)

        def mean(key: str) -> float:
            return np.mean([r[key] for r in recent]) if recent else float("nan")

        row = {
            "update": self.ppo.update_count,
            "decisions": self.decisions,
            "elapsed_s": round(self.elapsed, 1),
            "decisions_per_s": round(rate, 1),
            "episodes": self.episodes_done,
            "reward": mean("reward"),
            "spl": mean("spl"),
            "sr": mean("success"),
            "sna": mean("sna"),
            "distance_to_goal": mean("distance_to_goal"),
            **stats,
        }
        self._csv("train.csv", TRAIN_FIELDS, row)
        for k in ("reward", "spl", "sr", "sna", "distance_to_goal", "decisions_per_s", *stats):
            if k in row and np.isfinite(row[k]):
                writer.add_scalar(f"train/{k}", row[k], self.decisions)
        bar.update(1)
        postfix = {"dps": f"{rate:.0f}", "R": f"{row['reward']:.2f}", "SPL": f"{row['spl']:.2f}"}
        postfix["SR"] = f"{row['sr']:.2f}"
        if imitate:
            postfix.update(acc=f"{stats['imitation_accuracy']:.2f}", beta=f"{beta:.2f}")
        bar.set_postfix(postfix)
        return row

    def _validate_and_log(self, writer) -> None:
        """Process 0: validate (every process runs its share), log val.csv and the TensorBoard
        scalars, and keep ``best.pt`` when the validation ranks best by :func:`val_score`."""
        cfg = self.config
        val = self.validate()
        self._csv(
            "val.csv",
            VAL_FIELDS,
            {
                "update": self.ppo.update_count,
                "decisions": self.decisions,
                "elapsed_s": round(self.elapsed, 1),
                "episodes": cfg.train.val_episodes,
                "spl": val["spl"],
                "sr": val["success"],
                "sna": val["sna"],
                "distance_to_goal": val["distance_to_goal"],
            },
        )
        for k, v in val.items():
            writer.add_scalar(f"val/{k}", v, self.decisions)
        score = val_score(val)
        if self.best_score is None or score > self.best_score:
            self.best_spl, self.best_score = val["spl"], score
            self.save("best.pt")


def drop_rows_after(path: Path, update: int) -> int:
    """Remove the log rows of updates after ``update`` (a run killed between two checkpoints logged
    updates that its resume does again: without this they would appear twice), and a last row
    that a kill tore (no line end, too few fields). Returns how many rows went; the file is
    replaced atomically. A file whose header itself is torn goes: the next row writes a new one."""
    if not path.exists():
        return 0
    with path.open(newline="") as f:
        text = f.read()
    complete = text[: text.rfind("\n") + 1]  # what follows the last line end is a torn row
    rows = list(csv.reader(io.StringIO(complete)))
    if not rows or "update" not in rows[0]:
        path.unlink()
        return max(0, len(rows) - 1)
    col, width = rows[0].index("update"), len(rows[0])
    kept = [rows[0]] + [r for r in rows[1:] if len(r) == width and _update_of(r[col], update + 1) <= update]
    dropped = len(rows) - len(kept) + (complete != text)
    if dropped:
        checkpoint.write_atomically(path, lambda f: f.write(_csv_text(kept).encode()), "log")
    return dropped


def _update_of(field: str, otherwise: int) -> int:
    try:
        return int(field)
    except ValueError:
        return otherwise


def _csv_text(rows: list[list[str]]) -> str:
    out = io.StringIO()
    csv.writer(out).writerows(rows)
    return out.getvalue()


TEMPORARY = ("last.pt", "best.pt", "train.csv", "val.csv")  # the files whose writes go through a temporary


def remove_temporary_files(out: Path) -> list[Path]:
    """The temporary files of writes a kill interrupted (``last.pt<random>.tmp``, ...): never read
    (a resume loads the complete ``last.pt``), removed so that killed runs do not pile them up.
    Called under the run lock, when no other process writes into ``out``."""
    gone = [p for p in out.glob("*.tmp") if p.name.startswith(TEMPORARY)]
    for p in gone:
        p.unlink(missing_ok=True)
    return gone


def validation_rows(trainer: Trainer, rank: int = 0, world: int = 1) -> list[dict]:
    """Per-episode rows of process ``rank``'s share of the validation episodes (none when there
    are fewer episodes than processes)."""
    episodes = load_split("val_unheard")[: trainer.config.train.val_episodes][rank::world]
    if not episodes:
        return []
    trainer.policy.eval()
    try:
        rows, _, _ = evaluate(
            "",
            episodes,
            num_envs=min(8, len(episodes)),
            library=trainer.library,
            bank=trainer.env.audio.renderer.bank,
            seed=0,
            progress=False,
            config=trainer.config,
            policy=trainer.policy,
        )
    finally:
        trainer.policy.train()
    return rows


def gather_episodes(ended: list[dict], world: int) -> list[dict]:
    """The episodes that ended in this update on every process (rank order), on every process:
    train.csv's reward, SR and SPL then describe the whole run, not process 0's share of it."""
    gathered: list = [None] * world
    dist.all_gather_object(gathered, ended)
    return [m for part in gathered for m in part]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# A collective that waits longer than this for a peer fails instead of hanging (a rank that died
# without closing its sockets, a machine that went away). Validation is the longest a rank waits.
COLLECTIVE_TIMEOUT_S = 600


def _init_group(config: AgentConfig, rank: int, world: int, init_method: str) -> torch.device:
    """Join the process group on the backend the device needs; CUDA processes take their GPU."""
    device = resolve_device(config.train.device, rank_on_machine=local_rank() if "LOCAL_RANK" in os.environ else rank)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    dist.init_process_group(
        backend_for(device),
        init_method=init_method,
        rank=rank,
        world_size=world,
        timeout=datetime.timedelta(seconds=COLLECTIVE_TIMEOUT_S),
    )
    return device


def _worker(
    rank: int,
    world: int,
    port: int,
    config: AgentConfig,
    out_dir: str,
    seed: int,
    resume: bool,
    max_updates: int | None,
    parent: int,
    errors=None,
) -> None:
    die_with_parent(parent)
    os.environ["LOCAL_RANK"] = str(rank)  # --nproc: one machine, so the rank is the local rank (GPU index)
    _init_group(config, rank, world, f"tcp://127.0.0.1:{port}")
    try:
        Trainer(config, out_dir, seed, resume, rank, world, max_updates=max_updates).run()
        dist.barrier()  # rank 0 writes the last checkpoint: the group outlives every process's last collective
    except AvgenError as exc:  # bad input or a full disk: one line from the parent, as with one process
        if errors is None:
            raise
        errors.put(str(exc))
        sys.exit(1)  # spawn then ends the other processes, blocked in a collective
    finally:
        dist.destroy_process_group()


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int) -> None:
    """End this process when ``parent`` (the ``train`` that spawned it) dies: a SIGKILLed
    ``train`` otherwise leaves its DD-PPO processes training on, alone. On Linux the kernel sends
    SIGKILL (prctl PR_SET_PDEATHSIG); elsewhere a thread polls the parent once a second."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass
        else:
            if os.getppid() != parent:  # it died before prctl took effect
                os.kill(os.getpid(), signal.SIGKILL)
            return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def lost_peer(exc: BaseException) -> bool:
    """Whether ``exc`` is a collective failing because another rank is gone (gloo raises plain
    RuntimeErrors naming its transport; NCCL and the store raise DistErrors)."""
    text = str(exc)
    return isinstance(exc, dist.DistError) or ("gloo" in text and ("closed by peer" in text or "Connection" in text))


def run_under_torchrun(
    config: AgentConfig,
    out_dir: str | Path,
    seed: int,
    resume: bool,
    max_updates: int | None,
    command: str,
    progress: bool = True,
) -> dict:
    """This process's rank of a run whose processes torchrun started (on one machine or many).
    Every rank must run the same command: the config, folder, seed and resume flag are compared
    first and a rank that differs is named. Rank 0 checks the run folder, holds its lock and
    writes logs and checkpoints, as with ``--nproc``."""
    rank, world = torchrun_world()
    _init_group(config, rank, world, "env://")
    try:
        mine = {"config": flat_values(config), "out": str(out_dir), "seed": seed, "resume": resume}
        everyone: list = [None] * world
        dist.all_gather_object(everyone, mine)
        for r, theirs in enumerate(everyone):
            if theirs != mine:
                key = next((k for k in mine if theirs[k] != mine[k]), "config")
                if key == "config":
                    key = next(k for k in mine["config"] if theirs["config"].get(k) != mine["config"][k])
                raise checkpoint.CheckpointError(
                    f"rank {r} of {world} runs another training than rank {rank} ({key} differs);"
                    " start every rank with the same command"
                )
        problem: list = [None]
        lock = RunLock(out_dir)
        if rank == 0:
            try:
                check_run_folder(config, out_dir, resume, announce=True)
                lock.__enter__()
                with open(Path(out_dir) / "command.txt", "a") as f:
                    f.write(command + "\n")
            except AvgenError as exc:
                problem = [str(exc)]
        dist.broadcast_object_list(problem, src=0)  # a refused folder stops every rank, not only rank 0
        if problem[0] is not None:
            raise checkpoint.CheckpointError(problem[0] if rank == 0 else f"rank 0 refused the run: {problem[0]}")
        try:
            trainer = Trainer(config, out_dir, seed, resume, rank, world, progress=progress, max_updates=max_updates)
            stats = trainer.run()
            dist.barrier()
        except RuntimeError as exc:  # a peer died or went away: say so instead of a gloo traceback
            if not lost_peer(exc):
                raise
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
            raise checkpoint.CheckpointError(
                f"rank {rank} of {world} lost the process group ({first}); the run stopped at update"
                f" {trainer.ppo.update_count}: restart every rank with --resume to continue from last.pt"
            ) from None
        finally:
            lock.__exit__(None, None, None)
        return stats
    finally:
        dist.destroy_process_group()


def config_changes(before: AgentConfig, after: AgentConfig) -> list[tuple[str, object, object]]:
    """The dotted keys whose values differ between two configs, as (key, before, after)."""
    a, b = flat_values(before), flat_values(after)
    return [(key, a[key], b[key]) for key in a if a[key] != b[key]]


# What a resume may raise: the run's budget, not its recipe. A finished run (or one stopped by its
# time budget) goes on for longer; the lr and clip schedules then span the new ppo.updates from
# the resumed update on, and the imitation goes on only if the run is still imitating.
BUDGET_KEYS = ("ppo.updates", "imitation.updates", "train.max_minutes")
# What a resume may change either way: how often copies are kept, which does not touch the recipe
# (a run started before train.keep_every existed can keep snapshots from its resumed update on).
FREE_KEYS = ("train.keep_every",)


def budget_changes(saved: AgentConfig, config: AgentConfig, update: int) -> list[tuple[str, object, object]]:
    """The budget keys a resume at ``update`` raises (a CheckpointError for one it may not change)."""
    grown = []
    for key, was, now in config_changes(saved, config):
        if key in FREE_KEYS:
            grown.append((key, was, now))
            continue
        if key not in BUDGET_KEYS:
            continue
        if now < was and not (key == "train.max_minutes" and now == 0):
            raise checkpoint.CheckpointError(f"a resume may raise {key}, not lower it ({was!r} -> {now!r})")
        if key == "imitation.updates" and update > was:  # it has done PPO updates already
            raise checkpoint.CheckpointError(
                f"imitation.updates: the run stopped imitating at update {was}; a resume cannot start it again"
            )
        grown.append((key, was, now))
    return grown


def check_same_config(path: Path, saved: AgentConfig, config: AgentConfig, update: int | None = None) -> list:
    """A resume must continue the run it finds: refuse, naming the first key that differs. With
    ``update`` (the checkpoint's), the budget keys may grow: returns those that did."""
    grown = budget_changes(saved, config, update) if update is not None else []
    changed = [c for c in config_changes(saved, config) if c not in grown]
    if changed:
        key, was, now = changed[0]
        raise checkpoint.CheckpointError(
            f"{path}: the run was started with another config ({key} was {was!r}, now {now!r}"
            + (f", and {len(changed) - 1} more" if len(changed) > 1 else "")
            + "); resume it with the same --config, --preset, --nproc and --set overrides"
            + (
                " (only " + ", ".join(BUDGET_KEYS) + " may grow, and " + ", ".join(FREE_KEYS) + " change)"
                if update is not None
                else ""
            )
        )
    return grown


def check_run_folder(config: AgentConfig, out_dir: str | Path, resume: bool, announce: bool = False) -> None:
    """Refuse early (before any process starts) to overwrite a run, or to resume another one;
    ``announce``: say which budget keys a resume raises (once, from the command)."""
    last = Path(out_dir) / "last.pt"
    if resume:
        if not last.exists():
            raise checkpoint.CheckpointError(f"{last}: nothing to resume (no checkpoint in {out_dir})")
        data, saved = checkpoint.load(last, expect_agent=config.agent)
        for key, was, now in check_same_config(last, saved, config, int(data.get("update", 0))):
            if announce:
                what = "keeping copies differently" if key in FREE_KEYS else "a larger budget"
                print(f"train: resuming {out_dir} with {what}: {key} {was} -> {now}", flush=True)
    elif last.exists():
        raise checkpoint.CheckpointError(
            f"{out_dir} already holds a run (last.pt); use --resume to continue it or choose another --out"
        )


class RunLock:
    """``run.lock`` in a run folder, holding the PID of the training writing there: a second
    ``train`` into the same folder (another terminal, a forgotten background run) fails at once
    instead of interleaving its CSV rows and checkpoints with the first one's. A lock whose
    process is gone is taken over."""

    def __init__(self, out_dir: str | Path) -> None:
        self.path = Path(out_dir) / "run.lock"
        self.held = False

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = _lock_owner(self.path)
                if pid == os.getpid():
                    return self  # taken already by this process (the train tool, around its command.txt)
                if pid is not None and _alive(pid):
                    raise checkpoint.CheckpointError(
                        f"{self.path.parent} is in use by another training (pid {pid}); stop it or choose another --out"
                    ) from None
                self.path.unlink(missing_ok=True)  # stale: its process has gone
                continue
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n")
            self.held = True
            return self
        raise checkpoint.CheckpointError(f"{self.path}: cannot take the run lock")

    def __exit__(self, *exc) -> None:
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False


def _lock_owner(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def train(
    config: AgentConfig,
    out_dir: str | Path,
    seed: int | None = None,
    resume: bool = False,
    max_updates: int | None = None,
    progress: bool = True,
) -> dict:
    """Run a training in ``out_dir`` with the config's ``train.nproc`` processes."""
    nproc = config.train.nproc
    check_run_folder(config, out_dir, resume)
    with RunLock(out_dir):
        if nproc <= 1:
            return Trainer(config, out_dir, seed, resume, progress=progress, max_updates=max_updates).run()
        _spawn(config, out_dir, seed, resume, nproc, max_updates)
    return {}


def _spawn(
    config: AgentConfig, out_dir: str | Path, seed: int | None, resume: bool, nproc: int, max_updates: int | None
) -> None:
    import torch.multiprocessing as mp

    os.environ.setdefault("OMP_NUM_THREADS", str(config.train.threads))
    errors = mp.get_context("spawn").SimpleQueue()
    # spawn logs a warning as it ends the other processes after one failed: expected here
    logging.getLogger("torch.multiprocessing.spawn").setLevel(logging.ERROR)
    try:
        mp.spawn(
            _worker,
            args=(
                nproc,
                _free_port(),
                config,
                str(out_dir),
                config.train.seed if seed is None else seed,
                resume,
                max_updates,
                os.getpid(),
                errors,
            ),
            nprocs=nproc,
            join=True,
        )
    except mp.ProcessExitedException:
        if errors.empty():
            raise
        raise AvgenError(errors.get()) from None
