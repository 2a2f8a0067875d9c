"""Schedule encodings: random valid schedules and random-key (priority) decoding."""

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
    """A uniformly random valid schedule per problem: random task order, random real agents.

    It ignores waits and deadlines, so under ``exact`` semantics it may contain cycles.
    """
    task_mask, agent_mask = td["task_mask"], td["agent_mask"]
    device = generator.device if generator is not None else task_mask.device
    priority = torch.rand(task_mask.shape, generator=generator, device=device)
    weights = agent_mask.float().unsqueeze(1).expand(-1, task_mask.shape[-1], -1)
    flat = weights.reshape(-1, weights.shape[-1]).to(device)
    agent = torch.multinomial(flat, 1, generator=generator).view(task_mask.shape)
    return priority_schedule(priority.to(task_mask.device), agent.to(task_mask.device), task_mask)
