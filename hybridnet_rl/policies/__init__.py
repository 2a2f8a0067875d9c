"""Learned scheduling policies: the registry, :func:`get_policy`, and every policy module.

Importing this package imports each of its modules, which registers the policies they define
(``@register_policy("NAME")``: HybridNet and the step-based HetGAT scheduler), so a new policy
is one new module. ``get_policy(name, **config)`` builds a registered policy;
:mod:`hybridnet_rl.checkpoints` saves and loads them (``save_policy`` / ``load_policy``).
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Mapping
from typing import Any

from hybridnet_rl.policies.base import POLICIES, SchedulingPolicy, register_policy
from hybridnet_rl.policies.decoding import DECODE_STRATEGIES, get_decode_strategy
from hybridnet_rl.policies.hetgat_scheduler import HetGATScheduler
from hybridnet_rl.policies.hybridnet import HybridNetPolicy


def _import_modules() -> None:
    """Import every module of this package: each registers the policies it defines."""
    for module in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{module.name}")


_import_modules()

#: Config keys older checkpoints recorded that no policy takes any more: the semantics of
#: ``best_of_k`` now comes from the run's ``RunSettings`` at every call.
RETIRED_CONFIG_KEYS: tuple[str, ...] = ("semantics",)
#: Config keys added after checkpoints were shipped, with the value every checkpoint recorded
#: without them was trained and decodes with.
ADDED_CONFIG_KEYS: dict[str, Any] = {
    "scale_invariant": False,
    "dynamic_features": False,
    "assignment_features": False,
    "learning_features": False,
}


def get_policy(name: str, **config) -> SchedulingPolicy:
    """Instantiate the policy registered under ``name`` with constructor keywords ``config``."""
    if name not in POLICIES:
        raise KeyError(f"unknown policy {name!r}; choose from {sorted(POLICIES)}")
    return POLICIES[name](**config)


def current_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """A recorded policy config in today's shape: without :data:`RETIRED_CONFIG_KEYS` and with
    the :data:`ADDED_CONFIG_KEYS` it lacks, so that checkpoints saved before a key moved out
    of the policy, or before one was added, still load and compare equal to what they are."""
    kept = {k: v for k, v in config.items() if k not in RETIRED_CONFIG_KEYS}
    return {**ADDED_CONFIG_KEYS, **kept}


__all__ = [
    "ADDED_CONFIG_KEYS",
    "DECODE_STRATEGIES",
    "get_decode_strategy",
    "POLICIES",
    "RETIRED_CONFIG_KEYS",
    "HetGATScheduler",
    "HybridNetPolicy",
    "SchedulingPolicy",
    "register_policy",
    "current_config",
    "get_policy",
]
