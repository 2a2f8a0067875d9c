"""Uniformly random schedules: the floor every other method must beat."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from hybridnet_rl.solvers._common import compact_action, planning_inputs
from hybridnet_rl.solvers.base import Solver, register_solver


def random_schedule(td: TensorDict, generator: torch.Generator | None = None) -> torch.Tensor:
    """Draw one uniformly random complete schedule per problem.

    The list order is a uniform permutation of the real tasks and each task gets a uniform real
    agent, independently. Padding tasks and agents are never used.

    Args:
        td: problem batch (needs ``task_mask`` ``[B, N]`` and ``agent_mask`` ``[B, M]``).
        generator: torch generator for reproducibility (the global one if None).

    Returns:
        ``action`` ``[B, N, 2]`` int64, padding rows ``-1`` at the end.
    """
    task_mask, agent_mask = td["task_mask"], td["agent_mask"]
    b, n = task_mask.shape
    keys = torch.rand(b, n, generator=generator).masked_fill(~task_mask, 2.0)
    order = keys.argsort(dim=1)
    agent = torch.multinomial(agent_mask.float(), n, replacement=True, generator=generator)
    real = torch.arange(n) < task_mask.sum(1, keepdim=True)
    return compact_action(order, agent, real)


@register_solver("random")
class RandomSolver(Solver):
    """Uniformly random valid schedules (see :func:`random_schedule`), seeded by ``seed``.

    Each call draws fresh schedules from a generator created once from ``seed``, so a new solver
    with the same seed reproduces the same sequence of calls.
    """

    def __init__(self, seed: int = 0, **kwargs) -> None:
        super().__init__(seed=seed, **kwargs)
        self.generator = torch.Generator().manual_seed(seed)

    def solve(self, td: TensorDict) -> TensorDict:
        planning_inputs(td, self.duration_key)
        return TensorDict({"action": random_schedule(td, self.generator)}, batch_size=td.batch_size)
