"""Hydra configs of ``hybridnet-rl train`` (groups: env, policy, trainer, algorithm, logger,
experiment).

``config.yaml`` composes one option of each group; ``experiment/`` holds the recipes of the
shipped checkpoints (``hybridnet-rl train experiment=hybridnet-small``). The policy nodes are
plain ``_target_`` configs of the policy classes, so ``hydra.utils.instantiate`` builds them. The
env node keeps flat keys (``env.rounds=2``) that are the fields of
:class:`~hybridnet_rl.envs.RunSettings` next to a ``generator`` node;
:func:`~hybridnet_rl.trainers.schema.build_env` builds the environment from it.
"""

from __future__ import annotations

from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent
CONFIG_NAME = "config"
GROUPS: tuple[str, ...] = ("env", "policy", "trainer", "algorithm", "logger", "experiment")
