"""Checkpoints are data, never code: written atomically, read with ``torch.load(weights_only=True)``.

A checkpoint holds the model state, the optimiser state, every RNG state, the config (plain
dict), the git revision and the progress of the run; a shipped model keeps only what acting
needs. Loading checks the format and the agent type and says what is wrong.
"""

from __future__ import annotations

import errno
import json
import os
import pickle
import random
import subprocess
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np
import torch

from avgen_common.config import ConfigError, flat_values, from_dict, to_dict
from avgen_policy.config import AgentConfig
from avgen_sim.errors import AvgenError

FORMAT = "avgen-checkpoint"
VERSION = 1
MODEL_DIR = Path(__file__).resolve().parent / "models"


class CheckpointError(AvgenError):
    """A checkpoint is missing, corrupt, or of another agent."""


def git_revision() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=Path(__file__).resolve().parent
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "") if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def rng_state() -> dict:
    """Every global RNG, as plain data (weights_only checkpoints hold no NumPy objects)."""
    name, key, pos, has_gauss, gauss = np.random.get_state(legacy=True)
    return {
        "python": random.getstate(),
        "torch": torch.get_rng_state(),
        "numpy": {
            "name": name,
            "key": torch.from_numpy(key.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "gauss": float(gauss),
        },
    }


def set_rng_state(state: dict) -> None:
    random.setstate(_tuplify(state["python"]))
    n = state["numpy"]
    np.random.set_state((n["name"], n["key"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    torch.set_rng_state(state["torch"])


def _tuplify(x):
    return tuple(_tuplify(v) for v in x) if isinstance(x, (list, tuple)) else x


def save(path: str | Path, payload: dict) -> Path:
    """Write atomically and durably: a run killed (or a machine losing power) while saving keeps
    the previous checkpoint intact, and a full disk is one clear error, not a torn file."""
    path = Path(path)
    payload = {"format": FORMAT, "version": VERSION, **payload}
    return write_atomically(path, lambda f: torch.save(payload, f), "checkpoint")


def write_atomically(path: Path, write: Callable[[BinaryIO], None], what: str = "file") -> Path:
    """``write`` into a temporary file beside ``path``, fsync it, rename it onto ``path`` and
    fsync the folder: readers see the old file or the new one, never a part. An OSError (a full
    disk, a read-only folder) raises a one-line CheckpointError naming the file; the temporary
    file goes and the previous ``path`` stays as it was."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    except OSError as exc:
        raise CheckpointError(_write_error(path, exc, what)) from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a checkpoint is an ordinary file
        os.replace(tmp, path)
    except OSError as exc:
        raise CheckpointError(_write_error(path, exc, what)) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    fsync_dir(path.parent)
    return path


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new file in ``folder`` durable (POSIX: the entry lives in the folder).
    Best effort: a file system that cannot sync folders (EINVAL) has written the file already."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def _write_error(path: Path, exc: OSError, what: str) -> str:
    kept = f"; the previous {what} is kept" if path.exists() else ""
    return f"cannot write {what} {path}: {exc.strerror or exc}{kept}"


def resolve_model(spec: str) -> Path:
    """A checkpoint path, or the name of a shipped model (``av_nav``, ``av_wan``, ``av_gen``)."""
    path = Path(spec)
    if path.suffix == ".pt" or path.exists() or "/" in spec:
        return path
    shipped = MODEL_DIR / f"{spec}.pt"
    if shipped.exists():
        return shipped
    names = sorted(p.stem for p in MODEL_DIR.glob("*.pt"))
    raise CheckpointError(
        f"unknown model '{spec}': not a file, and the shipped models are "
        f"{', '.join(names) or '(none yet)'} (or use random / oracle)"
    )


def load(spec: str | Path, expect_agent: str | None = None) -> tuple[dict, AgentConfig]:
    path = resolve_model(str(spec))
    if not path.exists():
        raise CheckpointError(f"{path}: checkpoint not found")
    if path.is_dir():
        raise CheckpointError(f"{path}: a folder, not a checkpoint file")
    _check_archive(path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, zipfile.BadZipFile, RuntimeError, EOFError, ValueError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint ({first[:200]})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an {FORMAT} file")
    if data.get("version") != VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {data.get('version')!r} is not supported (this build reads {VERSION})"
        )
    try:
        config = from_dict(AgentConfig, data["config"])
    except (ConfigError, KeyError) as exc:
        raise CheckpointError(f"{path}: its config is invalid ({exc})") from None
    if expect_agent is not None and config.agent != expect_agent:
        raise CheckpointError(f"{path}: an {config.agent} checkpoint, but an {expect_agent} one is needed")
    model = data.get("model")
    if not isinstance(model, dict) or not all(isinstance(v, torch.Tensor) for v in model.values()):
        raise CheckpointError(f"{path}: has no model weights (a 'model' mapping of tensors)")
    bad = next((k for k, v in model.items() if v.is_floating_point() and not torch.isfinite(v).all()), None)
    if bad is not None:
        raise CheckpointError(f"{path}: weight {bad} has NaN or Inf values (damaged or tampered)")
    if is_ensemble(data):
        member_configs(data, path)  # a damaged member list: one clear error here, not in policy_node
    return data, config


def _check_archive(path: Path) -> None:
    """A checkpoint is a zip archive (torch.save): every member's CRC must match, which torch.load
    itself does not check - bytes changed inside a tensor would load silently. Reads in blocks."""
    if not zipfile.is_zipfile(path):
        return  # torch.load says what it is not
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
        raise CheckpointError(f"{path}: not a readable checkpoint ({str(exc).splitlines()[0][:200]})") from None
    if bad is not None:
        raise CheckpointError(f"{path}: damaged or tampered ({bad} does not match its checksum)")


def load_policy(spec: str | Path, expect_agent: str | None = None, device: str = "cpu"):
    """(policy in eval mode on ``device``, config, checkpoint dict) - the model state checked
    against the architecture the config describes. Weights load on the CPU first, so a checkpoint
    written on a GPU loads anywhere."""
    from avgen_policy.builders import build_policy
    from avgen_policy.devices import resolve_device

    target = resolve_device(device)
    data, config = load(spec, expect_agent)
    path = resolve_model(str(spec))
    if is_ensemble(data):
        from avgen_policy.ensemble import PolicyEnsemble

        configs = member_configs(data, path)
        policy = PolicyEnsemble([build_policy(c) for c in configs])
        what = f"an ensemble of {len(configs)} {config.agent} policies of these configs"
    else:
        policy, what = build_policy(config), f"an {config.agent} of this config"
    load_weights(policy, data, path, what)
    policy.eval()
    return policy.to(target), config, data


def is_ensemble(data: dict) -> bool:
    """A shipped seed ensemble (:mod:`avgen_policy.ensemble`) rather than one policy."""
    return "member_configs" in data


def member_configs(data: dict, path: str | Path) -> list[AgentConfig]:
    """The configs of an ensemble's members, checked to see the same observations."""
    from avgen_policy.ensemble import check_compatible

    raw = data.get("member_configs")
    if not isinstance(raw, list) or len(raw) < 2:
        raise CheckpointError(f"{path}: an ensemble needs a list of at least 2 member configs")
    try:
        configs = [from_dict(AgentConfig, c) for c in raw]
        check_compatible(configs)
    except (ConfigError, ValueError, TypeError) as exc:
        raise CheckpointError(f"{path}: its ensemble members are invalid ({exc})") from None
    return configs


def member(data: dict, index: int, path: str | Path) -> tuple[dict, AgentConfig]:
    """Member ``index`` of an ensemble checkpoint as a one-policy checkpoint (data, config); a
    one-policy checkpoint is its own member 0. For tools that need one network's weights."""
    if not is_ensemble(data):
        if index != 0:
            raise CheckpointError(f"{path}: one policy, not an ensemble: it has no member {index}")
        return data, from_dict(AgentConfig, data["config"])
    configs = member_configs(data, path)
    if not 0 <= index < len(configs):
        raise CheckpointError(f"{path}: an ensemble of {len(configs)} members has no member {index}")
    prefix = f"members.{index}."
    weights = {k[len(prefix) :]: v for k, v in data["model"].items() if k.startswith(prefix)}
    out = {k: v for k, v in data.items() if k not in ("member_configs", "members")}
    member_data = {**out, "config": data["member_configs"][index], "model": weights}
    provenance = (data.get("members") or [None] * len(configs))[index]
    if provenance is not None:
        member_data["provenance"] = provenance
    return member_data, configs[index]


def ensemble_payload(members: list[dict], path_of: list[str | Path]) -> dict:
    """One shipped file from several one-policy checkpoints: their weights under ``members.i.``,
    their configs, and member 0's config as the ensemble's (the observation settings they share)."""
    if len(members) < 2:
        raise CheckpointError("an ensemble needs at least 2 checkpoints")
    for data, path in zip(members, path_of, strict=True):
        if is_ensemble(data):
            raise CheckpointError(f"{path}: already an ensemble; give its members' checkpoints instead")
    agents = {d["agent"] for d in members}
    if len(agents) != 1:
        raise CheckpointError(f"an ensemble's members must be one agent kind, got {sorted(agents)}")
    configs = [d["config"] for d in members]
    member_configs({"member_configs": configs}, ", ".join(str(p) for p in path_of))
    weights = {f"members.{i}.{k}": v for i, d in enumerate(members) for k, v in d["model"].items()}
    return {"agent": members[0]["agent"], "config": configs[0], "member_configs": configs, "model": weights}


def load_weights(policy, data: dict, path: str | Path, what: str) -> None:
    """Copy checkpoint ``data``'s weights into ``policy``; a clear error naming ``what`` the
    policy is when they do not fit it (a missing, unexpected or differently shaped tensor)."""
    state = {k: v.float() for k, v in data["model"].items()}
    try:
        missing, unexpected = policy.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # a tensor of another shape
        missing, unexpected = [str(exc).strip().splitlines()[-1].strip()[:200]], []
    if missing or unexpected:
        raise CheckpointError(
            f"{path}: weights do not fit {what} (missing or wrong {missing[:3]}, unexpected {unexpected[:3]})"
        )


# Model settings a fine-tune may change: how the agent acts outside training, and the initial
# STOP bias (it only sets the weights a fine-tune replaces).
INIT_FREE_MODEL_KEYS = ("act_temperature", "act_stop_offset", "stop_bias")


def _read_commands(path: Path, key: str | None = None) -> list[str] | None:
    """The commands in a card (``key`` of its JSON) or in a run's ``command.txt``; None if unreadable."""
    try:
        text = path.read_text()
        commands = json.loads(text).get(key) if key else [line for line in text.splitlines() if line.strip()]
    except (OSError, ValueError, AttributeError):
        return None
    if isinstance(commands, list) and all(isinstance(c, str) for c in commands):
        return commands
    return None


def processes(data: dict) -> int:
    """How many DD-PPO processes trained the checkpoint, from what it did: each update adds
    num_envs x num_steps decisions per process (runs from before ``train.nproc`` existed do not
    record the count in their config)."""
    cfg, update = data["config"], int(data.get("update", 0))
    per_process = cfg["ppo"]["num_envs"] * cfg["ppo"]["num_steps"] * update
    if per_process > 0 and int(data.get("decisions", 0)) > 0:
        return max(1, round(int(data["decisions"]) / per_process))
    return int(cfg.get("train", {}).get("nproc", 1))


def provenance(data: dict, source: str | Path) -> dict:
    """Where a trained policy's weights came from: the run's counters in its checkpoint ``data``
    (a shipped model's members carry this record; a fine-tune's source gets it too)."""
    return {
        "source": str(source),
        "update": int(data.get("update", 0)),
        "decisions": int(data.get("decisions", 0)),
        "processes": processes(data),
        "episodes": int(data.get("episodes", 0)),
        "episodes_of": str(data.get("episodes_of", "process 0")),
        "metrics_of": str(data.get("metrics_of", "process 0")),
        "wall_time_s": float(data.get("elapsed_s", 0.0)),
        "seed": int(data.get("seed", 0)),
        "git": str(data.get("git", "")),
        "best_val_spl": float(data.get("best_spl", -1.0)),
        **({"init": data["init"]} if data.get("init") else {}),  # a fine-tune: the weights it began from
    }


def check_init(config: AgentConfig) -> tuple[dict, Path]:
    """The weights ``config.train.init`` names (member ``init_member`` of an ensemble) and their
    file, or a CheckpointError saying why a fine-tune cannot start from them: the checkpoint must
    be of the run's agent, see the same observations and have the run's model section, so a
    fine-tune cannot silently read its inputs otherwise (``spectrogram_log``, the map crop) or
    drop a head. The train tool calls it before it writes anything into the run folder."""
    from avgen_policy.ensemble import OBSERVATION_KEYS

    spec, index = config.train.init, config.train.init_member
    data, _ = load(spec, expect_agent=config.agent)
    path = resolve_model(spec)
    if not is_ensemble(data) and index:
        raise CheckpointError(f"train.init {path} holds one policy: train.init_member must be 0, got {index}")
    data, source = member(data, index, path)
    mine, theirs = flat_values(config), flat_values(source)
    keys = [".".join(k) for k in OBSERVATION_KEYS] + [f"model.{k}" for k in to_dict(config.model)]
    differ = [k for k in dict.fromkeys(keys) if k.split(".")[-1] not in INIT_FREE_MODEL_KEYS and mine[k] != theirs[k]]
    if differ:
        pairs = ", ".join(f"{k} = {theirs[k]!r} there, {mine[k]!r} here" for k in differ)
        raise CheckpointError(f"train.init {path} (member {index}) was trained otherwise: {pairs}")
    return data, path


def init_weights(policy, config: AgentConfig) -> dict:
    """Load ``config.train.init`` (:func:`check_init`) into a new run's ``policy``; returns where
    the weights came from (their provenance and, where known, the commands that made them)."""
    data, path = check_init(config)
    index = config.train.init_member
    load_weights(policy, data, path, f"the run's {config.agent} (train.init)")
    made = data.get("provenance") or provenance(data, path)  # a shipped member's record, or a run's counters
    out = {"path": str(path), "member": index, "git": git_revision(), "provenance": made}
    if path.with_suffix(".json").exists():  # a shipped model: its card's commands
        commands = _read_commands(path.with_suffix(".json"), "commands")
        commands = [c for c in commands if " evaluate " not in c] if commands else None
    else:  # a run's checkpoint: the commands of its run folder
        commands = _read_commands(path.parent / "command.txt") or _read_commands(path.parent.parent / "command.txt")
    if commands:
        out["commands"] = commands
    return out


def model_payload(policy: torch.nn.Module, config: AgentConfig) -> dict:
    return {"agent": config.agent, "config": to_dict(config), "model": policy.state_dict()}
