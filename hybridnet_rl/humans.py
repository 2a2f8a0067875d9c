"""Human learning curve ``y = c + k * exp(-beta * n)``, stochastic draws, and the estimator."""

from __future__ import annotations

import torch


def learning_curve(
    c: torch.Tensor, k: torch.Tensor, beta: torch.Tensor, repetitions: torch.Tensor
) -> torch.Tensor:
    """Duration after ``repetitions`` earlier executions, truncated to an integer (as the reference).

    Integer durations keep makespans integral, which the exact CP-SAT model relies on.
    """
    return torch.trunc(c + k * torch.exp(-beta * repetitions.to(c.dtype)))
