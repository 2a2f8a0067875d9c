"""Input checks shared by the solvers."""

from __future__ import annotations

import torch
from tensordict import TensorDict

REQUIRED_KEYS: tuple[str, ...] = (
    "task_mask",
    "agent_mask",
    "deadline",
    "wait",
    "wait_mask",
    "horizon",
)


def planning_inputs(td: TensorDict, duration_key: str) -> torch.Tensor:
    """Check that ``td`` is a problem batch and return the ``[B, N, M]`` planning durations."""
    if td.batch_dims != 1:
        raise ValueError(f"solvers take a batch with batch_size [B], got {list(td.batch_size)}")
    missing = [key for key in (*REQUIRED_KEYS, duration_key) if key not in td.keys()]
    if missing:
        raise KeyError(f"problem batch lacks {missing}; build it with problem.problem_batch")
    dur = td[duration_key]
    if dur.dim() != 3 or dur.shape[:2] != td["task_mask"].shape:
        raise ValueError(f"{duration_key} must be [B, N, M], got {list(dur.shape)}")
    if not td["agent_mask"].any(-1).all():
        raise ValueError("every problem needs at least one real agent")
    real = td["task_mask"][..., None] & td["agent_mask"][:, None, :]
    if not (dur[real] > 0).all():
        raise ValueError(f"{duration_key} must be positive (and not NaN) on real tasks and agents")
    return dur
