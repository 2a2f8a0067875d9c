"""Learned scheduling policies: HybridNet and the step-based HetGAT scheduler.

``get_policy(name, **config)`` builds a registered policy; ``save_checkpoint`` /
``load_checkpoint`` store ``{"policy": name, "config": config, "state_dict": ...}``, loadable
with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

from pathlib import Path

import torch

from hybridnet_rl.policies.base import DECODE_STRATEGIES, SchedulingPolicy
from hybridnet_rl.policies.hetgat_scheduler import HetGATScheduler
from hybridnet_rl.policies.hybridnet import HybridNetPolicy

POLICIES: dict[str, type[SchedulingPolicy]] = {
    HybridNetPolicy.name: HybridNetPolicy,
    HetGATScheduler.name: HetGATScheduler,
}
CHECKPOINT_KEYS: tuple[str, ...] = ("policy", "config", "state_dict")


class CheckpointError(ValueError):
    """A checkpoint is malformed or does not fit the policy it names."""


def get_policy(name: str, **config) -> SchedulingPolicy:
    """Instantiate the policy registered under ``name`` with constructor keywords ``config``."""
    if name not in POLICIES:
        raise KeyError(f"unknown policy {name!r}; choose from {sorted(POLICIES)}")
    return POLICIES[name](**config)


def save_checkpoint(
    policy: SchedulingPolicy, path: str | Path, train_config: dict | None = None
) -> Path:
    """Write ``policy`` (name, constructor config, weights) to ``path``, plus the training
    config that produced it (key ``train_config``) when given."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        "policy": policy.name,
        "config": dict(policy.config),
        "state_dict": policy.state_dict(),
    }
    if train_config is not None:
        state["train_config"] = train_config
    torch.save(state, path)
    return path


def load_checkpoint(path: str | Path, policy: str | None = None) -> SchedulingPolicy:
    """Rebuild the policy stored at ``path`` (``policy``: the name it must have, if given)."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as err:
        raise CheckpointError(f"{path}: not a readable policy checkpoint ({err})") from err
    if not isinstance(state, dict) or any(key not in state for key in CHECKPOINT_KEYS):
        raise CheckpointError(f"{path}: a policy checkpoint needs the keys {CHECKPOINT_KEYS}")
    name = state["policy"]
    if policy is not None and name != policy:
        raise CheckpointError(f"{path}: holds a {name!r} policy, not {policy!r}")
    if name not in POLICIES:
        raise CheckpointError(f"{path}: unknown policy {name!r}; choose from {sorted(POLICIES)}")
    try:
        model = get_policy(name, **state["config"])
    except TypeError as err:
        raise CheckpointError(f"{path}: config does not fit policy {name!r}: {err}") from err
    try:
        model.load_state_dict(state["state_dict"])
    except RuntimeError as err:
        raise CheckpointError(
            f"{path}: weights do not match a {name!r} policy with config {state['config']}: {err}"
        ) from err
    return model


__all__ = [
    "CHECKPOINT_KEYS",
    "DECODE_STRATEGIES",
    "POLICIES",
    "CheckpointError",
    "HetGATScheduler",
    "HybridNetPolicy",
    "SchedulingPolicy",
    "get_policy",
    "load_checkpoint",
    "save_checkpoint",
]
