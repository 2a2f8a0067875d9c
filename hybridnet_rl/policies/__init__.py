"""Learned scheduling policies: HybridNet and the step-based HetGAT scheduler.

``get_policy(name, **config)`` builds a registered policy; :mod:`hybridnet_rl.checkpoints`
saves and loads them (``save_policy`` / ``load_policy``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hybridnet_rl.policies.base import DECODE_STRATEGIES, SchedulingPolicy
from hybridnet_rl.policies.hetgat_scheduler import HetGATScheduler
from hybridnet_rl.policies.hybridnet import HybridNetPolicy

POLICIES: dict[str, type[SchedulingPolicy]] = {
    HybridNetPolicy.name: HybridNetPolicy,
    HetGATScheduler.name: HetGATScheduler,
}
#: Config keys older checkpoints recorded that no policy takes any more: the semantics of
#: ``best_of_k`` now comes from the run's ``RunSettings`` at every call.
RETIRED_CONFIG_KEYS: tuple[str, ...] = ("semantics",)


def get_policy(name: str, **config) -> SchedulingPolicy:
    """Instantiate the policy registered under ``name`` with constructor keywords ``config``."""
    if name not in POLICIES:
        raise KeyError(f"unknown policy {name!r}; choose from {sorted(POLICIES)}")
    return POLICIES[name](**config)


def current_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """A recorded policy config without :data:`RETIRED_CONFIG_KEYS` (what the constructors take
    today), so that checkpoints saved before a key moved out of the policy still load."""
    return {k: v for k, v in config.items() if k not in RETIRED_CONFIG_KEYS}


__all__ = [
    "DECODE_STRATEGIES",
    "POLICIES",
    "RETIRED_CONFIG_KEYS",
    "HetGATScheduler",
    "HybridNetPolicy",
    "SchedulingPolicy",
    "current_config",
    "get_policy",
]
