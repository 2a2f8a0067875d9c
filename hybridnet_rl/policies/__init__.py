"""Learned scheduling policies: HybridNet and the step-based HetGAT scheduler.

``get_policy(name, **config)`` builds a registered policy; :mod:`hybridnet_rl.checkpoints`
saves and loads them (``save_policy`` / ``load_policy``).
"""

from __future__ import annotations

from hybridnet_rl.policies.base import DECODE_STRATEGIES, SchedulingPolicy
from hybridnet_rl.policies.hetgat_scheduler import HetGATScheduler
from hybridnet_rl.policies.hybridnet import HybridNetPolicy

POLICIES: dict[str, type[SchedulingPolicy]] = {
    HybridNetPolicy.name: HybridNetPolicy,
    HetGATScheduler.name: HetGATScheduler,
}


def get_policy(name: str, **config) -> SchedulingPolicy:
    """Instantiate the policy registered under ``name`` with constructor keywords ``config``."""
    if name not in POLICIES:
        raise KeyError(f"unknown policy {name!r}; choose from {sorted(POLICIES)}")
    return POLICIES[name](**config)


__all__ = [
    "DECODE_STRATEGIES",
    "POLICIES",
    "HetGATScheduler",
    "HybridNetPolicy",
    "SchedulingPolicy",
    "get_policy",
]
