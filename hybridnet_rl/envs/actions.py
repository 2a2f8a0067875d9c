"""Random-key (priority) schedule encoding: every real-valued key vector is a valid schedule."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase


def priority_schedule(
    priority: torch.Tensor, agent: torch.Tensor, task_mask: torch.Tensor
) -> torch.Tensor:
    """Decode a random-key encoding into a schedule ``[B, N, 2]``.

    Real tasks are listed by increasing ``priority`` (ties keep task order), each with its
    ``agent``; padding tasks are dropped and their rows set to ``-1``. Every input gives a valid
    schedule as long as ``agent`` names real agents.

    Args:
        priority: ``[B, N]`` float keys.
        agent: ``[B, N]`` int agent of each task.
        task_mask: ``[B, N]`` real tasks.
    """
    keys = torch.where(task_mask, priority.float(), float("inf"))
    order = torch.sort(keys, dim=-1, stable=True).indices
    listed = torch.arange(order.shape[-1], device=order.device) < task_mask.sum(-1, keepdim=True)
    pairs = torch.stack([order, agent.long().gather(-1, order)], dim=-1)
    return torch.where(listed.unsqueeze(-1), pairs, -1)


def random_schedule(td: TensorDictBase, generator: torch.Generator | None = None) -> torch.Tensor:
    """One uniformly random complete schedule per problem ``[B, N, 2]``.

    The list order is a uniform permutation of the real tasks and each task gets a uniform real
    agent, independently; padding tasks and agents are never used. Draws happen on the CPU (where
    ``generator`` lives) and land on ``td``'s device.
    """
    task_mask, agent_mask = td["task_mask"], td["agent_mask"]
    b, n = task_mask.shape
    priority = torch.rand(b, n, generator=generator)
    agent = torch.multinomial(agent_mask.float().cpu(), n, replacement=True, generator=generator)
    return priority_schedule(priority.to(task_mask.device), agent.to(task_mask.device), task_mask)
