"""``python -m hybridnet_rl.train``: the torchrl-style entry point (``@hydra.main`` on the
package's configs, torchrl's ``instantiate_trainer``, then ``fit``).

Examples::

    python -m hybridnet_rl.train experiment=ci
    python -m hybridnet_rl.train env=medium trainer.baseline=greedy_rollout logger=wandb
    python -m hybridnet_rl.train experiment=ci --cfg job      # Hydra's own flags work too

It composes the same configs as ``hybridnet-rl train`` and builds the trainer through the same
factory (:class:`~hybridnet_rl.trainers.config.HybridNetTrainerConfig`); continuing a run
(``--resume``) and ``--print-config`` are ``hybridnet-rl train``'s. A bad override is one line
and exit status 2, before anything is built.
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from hybridnet_rl.commands.train import _check_syntax, _one_line, launch
from hybridnet_rl.configs import CONFIG_DIR, CONFIG_NAME
from hybridnet_rl.errors import UserError
from hybridnet_rl.trainers.build import compose_config
from hybridnet_rl.trainers.config import own_groups, register_configs, run_config

PROG = "python -m hybridnet_rl.train"


def _fail(message: str) -> None:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    sys.exit(2)


@hydra.main(config_path=str(CONFIG_DIR), config_name=CONFIG_NAME, version_base=None)
def _train(cfg: DictConfig) -> None:
    try:
        status = launch(run_config(cfg), command="hybridnet-rl train")
    except UserError as err:
        _fail(str(err))
    except ValueError as err:  # ConfigError: the trainer node names another factory
        _fail(" ".join(str(err).split()))
    sys.exit(status)


def main(argv: list[str] | None = None) -> None:
    """Check the overrides (one line, exit 2), then run Hydra's application on them."""
    argv = sys.argv[1:] if argv is None else argv
    overrides = [a for a in argv if "=" in a and not a.startswith("-")]
    try:
        _check_syntax(overrides)
        compose_config(overrides)
    except UserError as err:
        _fail(str(err))
    except Exception as err:  # Hydra's composition errors: one line, no traceback
        _fail(_one_line(str(err)))
    register_configs()
    sys.argv = [PROG, *argv]
    with own_groups():
        _train()


if __name__ == "__main__":
    main()
