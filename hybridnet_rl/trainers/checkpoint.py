"""Training checkpoints: everything needed to continue a run exactly.

A training checkpoint is a policy checkpoint (the keys of
:data:`hybridnet_rl.policies.CHECKPOINT_KEYS`, so ``--checkpoint run/last.pt`` works for
``solve``) plus the optimizer, lr scheduler and baseline states, the step, the RNG state and the
training config. It holds only tensors and plain Python values, loads with
``torch.load(weights_only=True)``, and is written atomically (a kill mid-write leaves the previous
file intact).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from hybridnet_rl.policies import CHECKPOINT_KEYS, CheckpointError, SchedulingPolicy

TRAINING_FORMAT = "hybridnet-rl-training"
FORMAT_VERSION = 1
TRAINING_KEYS: tuple[str, ...] = (
    *CHECKPOINT_KEYS,
    "format",
    "version",
    "step",
    "optimizer",
    "scheduler",
    "baseline",
    "rng",
    "train_config",
)


def save_training_checkpoint(path: str | Path, state: dict) -> Path:
    """Write ``state`` (all :data:`TRAINING_KEYS` but ``format``/``version``) to ``path``."""
    state = {"format": TRAINING_FORMAT, "version": FORMAT_VERSION, **state}
    missing = [key for key in TRAINING_KEYS if key not in state]
    if missing:
        raise ValueError(f"training state lacks {missing}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)
    return path


def load_training_checkpoint(path: str | Path) -> dict:
    """Read a training checkpoint; :class:`CheckpointError` if it is not one of this version."""
    path = Path(path)
    if path.is_dir():
        path = path / "last.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no training checkpoint at {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise CheckpointError(f"{path}: not a readable checkpoint ({err})") from err
    if not isinstance(state, dict) or state.get("format") != TRAINING_FORMAT:
        raise CheckpointError(
            f"{path}: not a training checkpoint (a policy-only checkpoint cannot be resumed; "
            "use it as trainer.init_checkpoint to start a new run from its weights)"
        )
    if state.get("version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: training checkpoint version {state.get('version')}, this code reads "
            f"version {FORMAT_VERSION}"
        )
    missing = [key for key in TRAINING_KEYS if key not in state]
    if missing:
        raise CheckpointError(f"{path}: training checkpoint lacks {missing}")
    return state


def check_policy_matches(
    state: dict, policy: SchedulingPolicy, source: str, ignore: tuple[str, ...] = ()
) -> None:
    """Load ``state``'s weights into ``policy``; :class:`CheckpointError` on any mismatch.

    The saved policy name and constructor config must equal the policy's, except the config
    keys in ``ignore`` (e.g. decoding options when only the weights are reused).
    """
    if state["policy"] != policy.name:
        raise CheckpointError(f"{source}: holds a {state['policy']!r} policy, not {policy.name!r}")
    saved, current = dict(state["config"]), dict(policy.config)
    diff = {
        key: (saved.get(key), current.get(key))
        for key in sorted(set(saved) | set(current))
        if key not in ignore and saved.get(key) != current.get(key)
    }
    if diff:
        lines = ", ".join(f"{k}: checkpoint {a!r} vs run {b!r}" for k, (a, b) in diff.items())
        raise CheckpointError(f"{source}: policy config does not match the run ({lines})")
    try:
        policy.load_state_dict(state["state_dict"])
    except RuntimeError as err:
        raise CheckpointError(f"{source}: weights do not fit the policy: {err}") from err
