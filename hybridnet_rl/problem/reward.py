"""Reward of one round (paper eq. 1; docs/reference-semantics.md §3.5)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from hybridnet_rl.constants import TRAIN_INFEASIBLE_COEF


def remaining_penalty(
    action: torch.Tensor,
    num_executed: torch.Tensor,
    durations: torch.Tensor,
    agent_mask: torch.Tensor,
) -> torch.Tensor:
    """``max_a sum_{pairs not executed} durations[task, a]``: the worst single agent doing every
    pair from the first failing one on (``[B]``; 0 when everything was executed).

    Args:
        action: ``[B, N, 2]`` schedule, padding rows ``-1``.
        num_executed: ``[B]`` pairs executed before the first failure.
        durations: ``[B, N, M]`` point estimates of the durations.
        agent_mask: ``[B, M]`` real agents.
    """
    b, n, _ = action.shape
    task = action[..., 0].long()
    rows = torch.arange(n, device=action.device)
    remaining = (rows >= num_executed.unsqueeze(-1)) & (task >= 0)  # [B, N] list rows
    rows_dur = durations.gather(1, task.clamp(0).unsqueeze(-1).expand(-1, -1, durations.shape[-1]))
    per_agent = (rows_dur * remaining.unsqueeze(-1)).sum(1)  # [B, M]
    return per_agent.masked_fill(~agent_mask, float("-inf")).amax(-1).clamp_min(0.0)


def schedule_reward(
    result: TensorDictBase,
    action: torch.Tensor,
    durations: torch.Tensor,
    agent_mask: torch.Tensor,
    infeasible_coef: float = TRAIN_INFEASIBLE_COEF,
) -> torch.Tensor:
    """Round reward ``[B]``: ``-makespan`` when feasible, else the infeasible penalty.

    Infeasible (paper eq. 1): ``-(makespan of the executed prefix + C_i * remaining_penalty)``,
    where the penalty sums ``durations`` over the pairs from the first failing one on and takes
    the worst agent. (The reference training env also divided the infeasible value by 3,
    docs/reference-semantics.md §3.5; nothing here needs that scale, so it is not offered.)

    Args:
        result: :func:`~hybridnet_rl.problem.schedule.evaluate_schedule` output (``feasible``,
            ``makespan``, ``num_executed``).
        action: ``[B, N, 2]`` the evaluated schedule.
        durations: ``[B, N, M]`` durations of the penalty term (the round's expected durations).
        agent_mask: ``[B, M]`` real agents.
        infeasible_coef: ``C_i``.
    """
    penalty = remaining_penalty(action, result["num_executed"], durations, agent_mask)
    infeasible = result["makespan"] + infeasible_coef * penalty
    return -torch.where(result["feasible"], result["makespan"], infeasible)
