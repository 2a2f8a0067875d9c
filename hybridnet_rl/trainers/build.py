"""From a Hydra config (``hybridnet_rl/configs``) to a ready :class:`HybridNetTrainer`.

The config is checked against :mod:`~hybridnet_rl.trainers.schema` first (once: a check
already made, with the files it read, is handed on as a
:class:`~hybridnet_rl.trainers.schema.CheckedConfig`) and built from the project's own classes
only (never by importing what a ``_target_`` string names), so a config read back from a
checkpoint cannot run code.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from hybridnet_rl.configs import CONFIG_DIR, CONFIG_NAME
from hybridnet_rl.device import resolve_device
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.spec import problem_batch
from hybridnet_rl.trainers.config import own_groups, register_configs, run_config
from hybridnet_rl.trainers.distributed import launch_rank
from hybridnet_rl.trainers.loggers import TrainingLogger
from hybridnet_rl.trainers.schema import (
    CheckedConfig,
    ConfigError,
    build_env,
    build_node,
    check_config,
)
from hybridnet_rl.trainers.trainer import HybridNetTrainer
from hybridnet_rl.trainers.validation import Validator


def compose_config(overrides: list[str] | tuple[str, ...] = (), entry: bool = False) -> DictConfig:
    """The run config composed from the packaged configs and Hydra ``overrides`` (``entry``:
    the composed config itself, whose ``trainer`` node is a ``HybridNetTrainerConfig``).

    Raises:
        ConfigError: an override makes the trainer node name another factory.
    """
    register_configs()  # configs/trainer/default.yaml starts from trainer/hybridnet
    with own_groups(), initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        cfg = compose(config_name=CONFIG_NAME, overrides=list(overrides))
    return cfg if entry else run_config(cfg)


def generator_label(cfg: DictConfig) -> str:
    """What ``cfg.env.generator`` draws: its preset's name, or e.g. ``n90-110-r4-h4``.

    Raises ``ValueError`` naming the ``env.generator`` key of a bad task range or team.
    """
    gen = cfg.env.generator
    team = {key: gen.get(key) for key in ("num_tasks", "num_robots", "num_humans")}
    if gen.get("components") is not None:  # a mixture's list (hybridnet_rl.problem.mixture)
        team["components"] = gen.components
    try:
        return get_generator(gen.name, **team).label
    except ValueError as err:
        raise ValueError(f"env.generator.{err}") from None


def run_name(cfg: DictConfig) -> str:
    if cfg.name:
        return str(cfg.name)
    policy = str(cfg.policy._target_).rsplit(".", 1)[-1].lower().removesuffix("policy")
    return f"{generator_label(cfg)}-{policy}-{time.strftime('%Y%m%d-%H%M%S')}"


def validation_problems(cfg: DictConfig):
    """The fixed validation batch: a data spec (``paper:medium``, a folder), or generated (a
    mixture's: every problem from its own component, :meth:`Generator.draw_batch`)."""
    val = cfg.trainer.validation
    if val.data:
        return problem_batch(load_data(str(val.data), limit=val.num_problems))
    generator = build_node(
        OmegaConf.to_container(cfg.env.generator), "env.generator", seed=val.seed
    )
    return generator.draw_batch(val.num_problems)


def build_trainer(
    cfg: DictConfig,
    out_dir: str | Path,
    wandb_id: str | None = None,
    callbacks=None,
    checked: CheckedConfig | None = None,
) -> HybridNetTrainer:
    """Build the env, policy, validator, logger and trainer that ``cfg`` describes.

    ``checked``: what :func:`check_config` returned for ``cfg`` with its files (used only if it
    holds this very config): the build neither checks ``cfg`` nor reads its label sets and init
    checkpoint again.

    Raises:
        ConfigError: ``cfg`` breaks the schema (checked before anything is built) or a class
            rejects its options.
    """
    out_dir = Path(out_dir)
    try:
        config = OmegaConf.to_container(cfg, resolve=True)
    except OmegaConfBaseException as err:
        raise ConfigError(" ".join(str(err).split())) from None
    if checked is None or checked.inputs is None or checked.config != config:
        checked = check_config(config)
    torch.manual_seed(cfg.seed)  # the policy's initial weights
    env = build_env(config["env"])
    policy = build_node(config["policy"], "policy")
    val = cfg.trainer.validation
    try:
        device = resolve_device(checked.options.device)  # runs recorded before it: the CPU
    except ValueError as err:
        raise ConfigError(f"trainer.device: {err}") from None
    try:
        validator = Validator(
            validation_problems(cfg),
            env.settings.replace(rounds=val.rounds, seed=val.seed),
            decodes=list(val.decodes),
            samples=val.samples,
            optimum=val.optimum,
            gantt_dir=out_dir / "gantt" if val.gantt else None,
            device=device,
        )
    except ValueError as err:
        raise ConfigError(f"trainer.validation: {err}") from None
    logger = None
    if launch_rank() == 0:  # under torchrun only rank 0 logs
        logger = TrainingLogger(
            list(cfg.logger.backends),
            out_dir,
            out_dir.name,
            project=cfg.logger.project,
            offline=cfg.logger.offline,
            wandb_id=wandb_id,
        )
        logger.log_hparams(config)
    try:
        return HybridNetTrainer(
            policy,
            env,
            checked.options,
            inputs=checked.inputs,
            seed=cfg.seed,
            validator=validator,
            out_dir=out_dir,
            logger=logger,
            config=config,
            callbacks=callbacks,
        )
    except ValueError as err:  # CheckpointError included
        raise ConfigError(f"trainer: {err}") from None


#: The check that :func:`prechecked` hands to :func:`make_trainer` (``None``: none).
_PRECHECKED: ContextVar[CheckedConfig | None] = ContextVar("prechecked", default=None)


@contextmanager
def prechecked(checked: CheckedConfig) -> Iterator[None]:
    """Hand ``checked`` to the :func:`make_trainer` calls inside the block.

    torchrl's ``instantiate_trainer`` gives the factory config data only. ``hybridnet-rl
    train`` checks the run config before it names the run and locks its folder; this lets the
    factory build from that check (and the files it read) instead of doing both again. The
    factory uses it only for the very config it checked (else it checks what it got).
    """
    token = _PRECHECKED.set(checked)
    try:
        yield
    finally:
        _PRECHECKED.reset(token)


def make_trainer(
    *,
    env,
    policy,
    logger,
    name,
    out_dir,
    seed,
    resume: str | None = None,
    wandb_id: str | None = None,
    **options,
) -> HybridNetTrainer:
    """The factory of :class:`~hybridnet_rl.trainers.config.HybridNetTrainerConfig`: the run
    config its nodes make up is built by :func:`build_trainer`, which checks it against the
    schema first (and restored from ``resume``, the project's ``last.pt`` or run folder).

    Raises:
        ConfigError: the run config breaks the schema (nothing is built then).
        CheckpointError: ``resume`` does not fit the run.
    """
    cfg = OmegaConf.create(
        {
            "env": env,
            "policy": policy,
            "trainer": options,
            "logger": logger,
            "name": name,
            "out_dir": out_dir,
            "seed": seed,
        }
    )
    trainer = build_trainer(cfg, out_dir, wandb_id=wandb_id, checked=_PRECHECKED.get())
    if resume is not None:
        trainer.restore(resume)
    return trainer
