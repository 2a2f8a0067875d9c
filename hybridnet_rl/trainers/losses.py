"""Policy-gradient pieces: discounted returns over rounds, advantages, the REINFORCE loss.

Tensors are ``[B, K, R]``: ``B`` problems, ``K`` sampled episodes of each, ``R`` rounds (one
schedule per round, docs/reference-semantics.md §6).
"""

from __future__ import annotations

import torch

#: Default discount over rounds (paper, reference ``--gamma``).
DEFAULT_GAMMA: float = 0.99
#: Added to the advantage's std when normalizing it.
NORMALIZE_EPS: float = 1e-8


def discounted_returns(rewards: torch.Tensor, gamma: float = DEFAULT_GAMMA) -> torch.Tensor:
    """``G_t = sum_{t' >= t} gamma^(t'-t) r_t'`` along the last (round) dimension."""
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    out = torch.empty_like(rewards)
    running = torch.zeros_like(rewards[..., 0])
    for t in range(rewards.shape[-1] - 1, -1, -1):
        running = rewards[..., t] + gamma * running
        out[..., t] = running
    return out


def normalize_advantage(advantage: torch.Tensor, eps: float = NORMALIZE_EPS) -> torch.Tensor:
    """``(A - mean) / (std + eps)`` over every entry (the reference normalizes all B x R)."""
    if advantage.numel() < 2:
        return advantage - advantage.mean()
    return (advantage - advantage.mean()) / (advantage.std() + eps)


def reinforce_loss(
    advantage: torch.Tensor,
    log_prob: torch.Tensor,
    entropy: torch.Tensor | None = None,
    entropy_coef: float = 0.0,
) -> torch.Tensor:
    """``mean_{b,k} sum_t [-A · log pi - entropy_coef · H]``.

    ``log_prob`` is the schedule's ``log pi_task + log pi_agent`` of each round; the advantage is
    a constant (detached). Summed over rounds as the paper's estimator, averaged over episodes
    so that the step size does not grow with the batch.
    """
    per_round = -(advantage.detach() * log_prob)
    if entropy is not None and entropy_coef:
        per_round = per_round - entropy_coef * entropy
    return per_round.sum(-1).mean()
