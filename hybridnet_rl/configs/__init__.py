"""Hydra configs of ``hybridnet-rl train`` (groups: env, policy, trainer, logger, experiment).

``config.yaml`` composes one option of each group; ``experiment/`` holds the recipes of the
shipped checkpoints (``hybridnet-rl train experiment=hybridnet-small``). The env and policy
nodes are plain ``_target_`` configs of :class:`~hybridnet_rl.envs.MultiRoundSchedulingEnv` and
the policy classes, so ``hydra.utils.instantiate`` (or a TorchRL Hydra config) builds them.
"""

from __future__ import annotations

from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent
CONFIG_NAME = "config"
GROUPS: tuple[str, ...] = ("env", "policy", "trainer", "logger", "experiment")
