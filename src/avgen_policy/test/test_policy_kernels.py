"""Training on the compiled kernels takes the same actions as on the NumPy reference path."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from smoke import make_easy_episodes, smoke_config

from avgen_policy.trainer import Trainer
from avgen_sim import kernels


def rollout_actions(tmp_path, mode: str, imitation: int) -> tuple[list[np.ndarray], dict]:
    """The actions of a 2-update run (4 envs x 16 decisions each), and its final weights."""
    cfg = smoke_config()
    cfg = dataclasses.replace(
        cfg,
        train=dataclasses.replace(cfg.train, kernels=mode),
        imitation=dataclasses.replace(cfg.imitation, updates=imitation),
    )
    _, episodes = make_easy_episodes()
    trainer = Trainer(cfg, tmp_path / mode, max_updates=2, episodes=episodes, progress=False)
    trainer.validate_at_end = False
    taken: list[np.ndarray] = []
    step = trainer.env.step

    def recording_step(actions):
        taken.append(np.asarray(actions).copy())
        return step(actions)

    trainer.env.step = recording_step
    try:
        trainer.run()
    finally:
        kernels.select(None)
    return taken, {k: v.detach().clone() for k, v in trainer.policy.state_dict().items()}


def test_a_two_update_run_takes_the_same_actions_on_both_paths(tmp_path):
    for imitation in (0, 2):  # PPO, and the DAgger warm start (oracle labels, mixed actions)
        compiled, w_compiled = rollout_actions(tmp_path / f"i{imitation}", "compiled", imitation)
        reference, w_reference = rollout_actions(tmp_path / f"i{imitation}", "reference", imitation)
        assert len(compiled) == len(reference) == 2 * 16
        for t, (a, b) in enumerate(zip(compiled, reference, strict=True)):
            assert np.array_equal(a, b), f"imitation={imitation}: step {t} differs: {a} vs {b}"
        for name, value in w_compiled.items():  # the same observations, so the same updates
            torch.testing.assert_close(value, w_reference[name], rtol=1e-5, atol=1e-6, msg=name)
