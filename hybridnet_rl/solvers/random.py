"""Uniformly random schedules: the floor every other method must beat."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from hybridnet_rl.envs.actions import random_schedule
from hybridnet_rl.envs.settings import RunSettings
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import Solver, register_solver


@register_solver("random")
class RandomSolver(Solver):
    """Uniformly random valid schedules (see :func:`random_schedule`), seeded by the run's seed.

    Each call draws fresh schedules from a generator created once from ``seed``, so a new solver
    with the same seed reproduces the same sequence of calls.
    """

    def __init__(self, settings: RunSettings | None = None, **kwargs) -> None:
        super().__init__(settings, **kwargs)
        self.generator = torch.Generator().manual_seed(self.seed)

    def solve(self, td: TensorDict) -> TensorDict:
        planning_inputs(td, self.duration_key)
        return TensorDict({"action": random_schedule(td, self.generator)}, batch_size=td.batch_size)
