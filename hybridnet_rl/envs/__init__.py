"""Environments: the batched TorchRL :class:`MultiRoundSchedulingEnv` and a gymnasium adapter.

Importing this package registers the gymnasium id ``hybridnet_rl/MultiRoundScheduling-v0``.
"""

from __future__ import annotations

from hybridnet_rl.envs import gym_env
from hybridnet_rl.envs.actions import priority_schedule
from hybridnet_rl.envs.multi_round import RESULT_KEYS, MultiRoundSchedulingEnv, executed_pairs
from hybridnet_rl.envs.reward import remaining_penalty, schedule_reward

ENVS: dict[str, type] = {"multi_round": MultiRoundSchedulingEnv}


def get_env(name: str = "multi_round", **kwargs) -> MultiRoundSchedulingEnv:
    """Build environment ``name`` (see :data:`ENVS`) with ``kwargs``.

    ``generator`` may be a preset name (``"small"``, ``"medium"``, ``"large"``).
    """
    if name not in ENVS:
        raise ValueError(f"unknown environment {name!r}; choose from {sorted(ENVS)}")
    return ENVS[name](**kwargs)


gym_env.register()

__all__ = [
    "ENVS",
    "RESULT_KEYS",
    "MultiRoundSchedulingEnv",
    "executed_pairs",
    "gym_env",
    "get_env",
    "priority_schedule",
    "remaining_penalty",
    "schedule_reward",
]
