"""Random-key (priority) schedule encoding: every real-valued key vector is a valid schedule."""

from __future__ import annotations

import torch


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
