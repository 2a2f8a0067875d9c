"""Environments: the batched TorchRL :class:`MultiRoundSchedulingEnv`, its :class:`RunSettings`,
and a gymnasium adapter (registered as ``hybridnet_rl/MultiRoundScheduling-v0`` on
``import hybridnet_rl``).
"""

from __future__ import annotations

from hybridnet_rl.envs.actions import priority_schedule
from hybridnet_rl.envs.config import settings_from_config
from hybridnet_rl.envs.multi_round import RESULT_KEYS, MultiRoundSchedulingEnv, executed_pairs
from hybridnet_rl.envs.settings import RETIRED_ENV_OPTIONS, RunSettings
from hybridnet_rl.problem.reward import remaining_penalty, schedule_reward

__all__ = [
    "RESULT_KEYS",
    "RETIRED_ENV_OPTIONS",
    "MultiRoundSchedulingEnv",
    "RunSettings",
    "executed_pairs",
    "priority_schedule",
    "remaining_penalty",
    "schedule_reward",
    "settings_from_config",
]
