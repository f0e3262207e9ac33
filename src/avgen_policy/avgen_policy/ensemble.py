"""Several independently trained policies that act as one (a seed ensemble).

Runs of one recipe that differ only in their seed fail on different episodes: on the first 500
val_unheard episodes two AV-GeN runs reached 47.8 % and 45.8 % alone and 51.6 % together, three
runs 54.2 % (CHANGELOG, 2026-12-24). The ensemble averages the members' log-probabilities (a
product of experts: an action wins only if no member rules it out) and their values; every member
keeps its own GRU state, and the ensemble's state is the members' states side by side, so
:class:`avgen_policy.agent.Agent`, evaluation and policy_node drive it as one policy.

An ensemble is for acting only: it has no AFSO loss, goal head or optimiser of its own. A
training run starts from one of its members (``train.init`` with ``train.init_member``), not
from the whole.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from avgen_policy.config import AgentConfig

# What the observation depends on: members that differ here would need different inputs.
OBSERVATION_KEYS = (
    ("agent",),
    ("env", "grid_size"),
    ("env", "onset_mode"),
    ("env", "map_crop"),
    ("env", "map_pool"),
    ("model", "map_size"),
    ("model", "acoustic_crop"),
    ("model", "spectrogram_shape"),
    ("model", "depth_shape"),
)


def _value(config: AgentConfig, path: tuple[str, ...]):
    value = config
    for key in path:
        value = getattr(value, key)
    return value


def check_compatible(configs: Sequence[AgentConfig]) -> None:
    """Members must see the same observation and choose among the same actions."""
    if len(configs) < 2:
        raise ValueError(f"an ensemble needs at least 2 members, got {len(configs)}")
    first = configs[0]
    for i, other in enumerate(configs[1:], start=1):
        for path in OBSERVATION_KEYS:
            a, b = _value(first, path), _value(other, path)
            if a != b:
                raise ValueError(
                    f"ensemble member {i} has {'.'.join(path)} = {b!r} where member 0 has {a!r}: "
                    "its members must see the same observations"
                )


class PolicyEnsemble(nn.Module):
    """Members of one agent kind acting as one policy (the RecurrentPolicy interface for acting)."""

    def __init__(self, members: Sequence[nn.Module]) -> None:
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {len(members)}")
        first = members[0]
        for i, m in enumerate(members[1:], start=1):
            if (m.kind, m.num_actions) != (first.kind, first.num_actions):
                raise ValueError(f"ensemble member {i} is an {m.kind} policy, member 0 an {first.kind} one")
        self.members = nn.ModuleList(members)
        self.config = first.config  # the model settings of member 0 (the inputs are every member's)
        self.kind = first.kind
        self.num_actions = first.num_actions
        self.stop_action = first.stop_action
        self.goal = None  # no goal head: goal-greedy evaluation says so
        self._sizes = [m.config.hidden for m in members]

    def initial_state(self, batch: int) -> torch.Tensor:
        return torch.cat([m.initial_state(batch) for m in self.members], dim=-1)

    def forward(self, obs: dict[str, torch.Tensor], state: torch.Tensor, masks: torch.Tensor):
        """One step for a batch: mean log-probabilities (masked actions stay masked), mean value,
        the members' new states side by side, and member 0's audio features."""
        parts = torch.split(state, self._sizes, dim=-1)
        outs = [m(obs, s, masks) for m, s in zip(self.members, parts, strict=True)]
        log_probs = torch.stack([torch.log_softmax(o[0], dim=-1) for o in outs]).mean(dim=0)
        values = torch.stack([o[1] for o in outs]).mean(dim=0)
        return log_probs, values, torch.cat([o[2] for o in outs], dim=-1), outs[0][3]
