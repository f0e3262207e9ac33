"""Where the network runs: ``train.device``, ``evaluate --device`` and policy_node's ``device``.

The simulation always runs on the CPU; the policy's forward passes and the PPO update run on the
device. ``auto`` takes the GPU of this process's ``LOCAL_RANK`` where CUDA is available (one GPU
per process under torchrun or ``--nproc``), else the CPU. The process group's backend follows the
device: NCCL for CUDA tensors, gloo for CPU ones (NCCL collectives on CPU tensors fail).
"""

from __future__ import annotations

import os
import re
from typing import TYPE_CHECKING

from avgen_sim.errors import AvgenError

if TYPE_CHECKING:  # torch is imported where a device is resolved: checking a spec needs none
    import torch

DEVICE_SPEC = re.compile(r"^(auto|cpu|cuda|cuda:\d+)$")


class DeviceError(AvgenError, ValueError):
    """A device that cannot be had here, said in one line with what to do instead."""


def check_spec(spec: str) -> str:
    if not isinstance(spec, str) or not DEVICE_SPEC.match(spec):
        raise DeviceError(f"device must be auto, cpu, cuda or cuda:N, got {spec!r}")
    return spec


def local_rank() -> int:
    """This process's index on its machine (torchrun's ``LOCAL_RANK``; 0 without torchrun)."""
    try:
        return int(os.environ.get("LOCAL_RANK", "0"))
    except ValueError:
        raise DeviceError(f"LOCAL_RANK must be an integer, got {os.environ['LOCAL_RANK']!r}") from None


def torchrun_world() -> tuple[int, int] | None:
    """(rank, world size) when this process was started by torchrun (or another launcher that sets
    torch.distributed's environment), else None."""
    keys = ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT")
    present = [k for k in keys if k in os.environ]
    if not present:
        return None
    if len(present) < len(keys):
        missing = ", ".join(k for k in keys if k not in os.environ)
        raise DeviceError(
            f"torch.distributed's environment is incomplete ({missing} not set); start the run with torchrun"
            " or unset RANK / WORLD_SIZE / LOCAL_RANK / MASTER_ADDR / MASTER_PORT"
        )
    try:
        rank, world = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    except ValueError:
        raise DeviceError("RANK and WORLD_SIZE must be integers") from None
    return rank, world


def resolve_device(spec: str = "auto", rank_on_machine: int | None = None) -> torch.device:
    """The torch device that ``spec`` names for this process."""
    import torch

    check_spec(spec)
    rank = local_rank() if rank_on_machine is None else rank_on_machine
    available = torch.cuda.is_available()
    if spec == "cpu" or (spec == "auto" and not available):
        return torch.device("cpu")
    if not available:
        raise DeviceError(
            f"device {spec!r} asked for, but this machine has no CUDA device (torch {torch.__version__}, "
            "torch.cuda.is_available() is False); use device auto or cpu"
        )
    count = torch.cuda.device_count()
    index = int(spec.split(":")[1]) if ":" in spec else rank % count
    if index >= count:
        raise DeviceError(f"device {spec!r} asked for, but this machine has {count} CUDA device(s) (0..{count - 1})")
    return torch.device("cuda", index)


def backend_for(device: torch.device) -> str:
    """torch.distributed's backend for tensors on ``device``."""
    return "nccl" if device.type == "cuda" else "gloo"


__all__ = ["DeviceError", "backend_for", "check_spec", "local_rank", "resolve_device", "torchrun_world"]
