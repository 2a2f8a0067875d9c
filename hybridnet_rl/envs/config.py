"""The Hydra ``env`` config group (``hybridnet_rl/configs/env``) as an environment.

The group keeps flat keys (``env.rounds``, ``env.semantics``, ``env.stochastic`` ...) so that
command-line overrides stay short; they are exactly the fields of
:class:`~hybridnet_rl.envs.RunSettings`, next to ``generator`` (a Hydra node).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hybridnet_rl.envs.multi_round import MultiRoundSchedulingEnv
from hybridnet_rl.envs.settings import RunSettings

#: The ``_target_`` the env group names (the one environment class).
ENV_TARGET = "hybridnet_rl.envs.MultiRoundSchedulingEnv"


def settings_from_config(config: Mapping[str, Any]) -> RunSettings:
    """The :class:`RunSettings` of an ``env`` config (every key but ``_target_``/``generator``).

    Raises:
        ValueError: an unknown key, a bad value, or another ``_target_``.
    """
    options = _plain(config)
    target = options.pop("_target_", ENV_TARGET)
    if target != ENV_TARGET:
        raise ValueError(f"env._target_ must be {ENV_TARGET}, got {target!r}")
    options.pop("generator", None)
    return RunSettings.from_mapping(options, source="env")


def env_from_config(config: Mapping[str, Any], **env_kwargs: Any) -> MultiRoundSchedulingEnv:
    """The environment of an ``env`` config: its generator (instantiated) and its settings.

    ``env_kwargs`` go to :class:`MultiRoundSchedulingEnv` (``batch_size``, ``device``).
    """
    from hydra.utils import instantiate  # only configs need Hydra

    if "generator" not in config:
        raise ValueError("env config has no generator")
    generator = instantiate(config["generator"])
    return MultiRoundSchedulingEnv(
        generator=generator, settings=settings_from_config(config), **env_kwargs
    )


def _plain(config: Mapping[str, Any]) -> dict[str, Any]:
    from omegaconf import DictConfig, OmegaConf

    if isinstance(config, DictConfig):
        return OmegaConf.to_container(config, resolve=True)
    return dict(config)
