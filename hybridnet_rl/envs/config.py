"""The Hydra ``env`` config group (``hybridnet_rl/configs/env``) as :class:`RunSettings`.

The group keeps flat keys (``env.rounds``, ``env.semantics``, ``env.stochastic`` ...) so that
command-line overrides stay short; they are exactly the fields of
:class:`~hybridnet_rl.envs.RunSettings`, next to ``generator`` (a node of its own). The trainer
builds the environment from a checked config (:func:`hybridnet_rl.trainers.schema.build_env`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hybridnet_rl.envs.settings import RunSettings

#: The ``_target_`` names of the env group (the one environment class, as exported or defined).
ENV_TARGETS: tuple[str, ...] = (
    "hybridnet_rl.envs.MultiRoundSchedulingEnv",
    "hybridnet_rl.envs.multi_round.MultiRoundSchedulingEnv",
)


def settings_from_config(config: Mapping[str, Any]) -> RunSettings:
    """The :class:`RunSettings` of an ``env`` config (every key but ``_target_``/``generator``).

    Raises:
        ValueError: an unknown key, a bad value, or another ``_target_``.
    """
    options = _plain(config)
    target = options.pop("_target_", ENV_TARGETS[0])
    if target not in ENV_TARGETS:
        raise ValueError(f"env._target_ must be {ENV_TARGETS[0]}, got {target!r}")
    options.pop("generator", None)
    return RunSettings.from_mapping(options, source="env")


def _plain(config: Mapping[str, Any]) -> dict[str, Any]:
    from omegaconf import DictConfig, OmegaConf

    if isinstance(config, DictConfig):
        return OmegaConf.to_container(config, resolve=True)
    return dict(config)
