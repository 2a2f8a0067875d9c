"""``HybridNetTrainerConfig``: the ``trainer`` node as a torchrl ``TrainerConfig``.

The dataclass is stored in Hydra's ConfigStore as ``trainer/hybridnet``, beside torchrl's
``trainer/ppo``, ``trainer/reinforce``..., and ``configs/trainer/default.yaml`` starts from it.
Its option fields are derived from :class:`~hybridnet_rl.trainers.options.TrainerOptions`,
the one place a trainer option is named, with its default, doc and rule.
Its ``_target_`` is :func:`~hybridnet_rl.trainers.build.make_trainer` with ``_recursive_:
false``, so torchrl's ``instantiate_trainer`` hands the nodes to that factory as data: Hydra
builds nothing a config names; the factory checks the whole run config against
:mod:`~hybridnet_rl.trainers.schema` and builds it from the project's own classes.

A *run config* (what checkpoints and ``<run>/config.yaml`` store, what the schema checks) is
the composed config without the keys this class adds (:data:`ENTRY_KEYS`); :func:`run_config`
and :func:`entry_config` convert one into the other.

Thin overrides of torchrl's config system, and why:

* resume: ``instantiate_trainer`` resumes from a top-level ``resume`` key by reading torchrl's
  checkpoint format, re-composing the config stored there and letting Hydra instantiate it,
  then ``load_from_file``. The project's checkpoints are its own (atomic, checksummed,
  ``weights_only``), and a stored config must be checked before anything is built from it, so
  the top-level ``resume`` key is refused by the schema and a run continues through the
  factory's ``resume`` field (``hybridnet-rl train --resume``, which checks the stored config
  first).
* :func:`own_groups`: torchrl's ConfigStore entries of the package's ``env`` and ``logger``
  groups are set aside while the package's configs are composed (see there).
* ``python -m hybridnet_rl.train`` composes once before ``@hydra.main`` runs, because Hydra
  reports a bad override in several lines and exits with status 1; the project's rule is one
  line and status 2.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf
from torchrl.trainers.algorithms.configs.trainers import TrainerConfig

from hybridnet_rl.configs import GROUPS
from hybridnet_rl.trainers.options import TrainerOptions
from hybridnet_rl.value_rules import ConfigError

#: The factory every ``trainer`` node must name.
FACTORY = "hybridnet_rl.trainers.build.make_trainer"
#: Run-config nodes the factory receives by interpolation (besides the trainer options).
LINKED = ("env", "policy", "logger", "name", "out_dir", "seed")
#: Keys of the trainer node that are not trainer options.
ENTRY_KEYS = ("_target_", "_recursive_", *LINKED, "resume", "wandb_id")


def _option_fields() -> list[tuple[str, Any, Any]]:
    """The fields of :class:`HybridNetTrainerConfig` that are the trainer options: each
    :class:`~hybridnet_rl.trainers.options.TrainerOptions` field with its default, typed ``Any``
    because the options check their own values, with one-line messages."""
    out = []
    for item in dataclasses.fields(TrainerOptions):
        if item.default_factory is not dataclasses.MISSING:
            default = field(default_factory=item.default_factory)
        else:
            default = field(default=item.default)
        out.append((item.name, Any, default))
    return out


#: Everything of the trainer node but the options, with the node's ``_target_``.
_ENTRY_FIELDS: list[tuple[str, Any, Any]] = [
    ("validation", Any, field(default=MISSING)),  # configs/trainer/default.yaml
    *((key, Any, field(default=f"${{{key}}}")) for key in LINKED),
    ("resume", str | None, field(default=None)),
    ("wandb_id", str | None, field(default=None)),
    ("_target_", str, field(default=FACTORY)),
    ("_recursive_", bool, field(default=False)),
]

HybridNetTrainerConfig = dataclasses.make_dataclass(
    "HybridNetTrainerConfig",
    [*_option_fields(), *_ENTRY_FIELDS],
    bases=(TrainerConfig,),
    namespace={
        "__module__": __name__,
        "__doc__": """Hydra config of :class:`~hybridnet_rl.trainers.HybridNetTrainer`
    (``trainer/hybridnet``).

    Its option fields are derived from
    :class:`~hybridnet_rl.trainers.options.TrainerOptions` (names and defaults; typed ``Any``,
    because the options check their own values, with one-line messages); ``validation`` comes
    from ``configs/trainer/default.yaml``. ``env``, ``policy``, ``logger``, ``name``,
    ``out_dir`` and ``seed`` point at the run config's top-level nodes; ``resume`` (a
    ``last.pt`` or run folder) and ``wandb_id`` continue a run with the project's checkpoints.
    """,
    },
)


def register_configs() -> None:
    """Store :class:`HybridNetTrainerConfig` as ``trainer/hybridnet`` in Hydra's ConfigStore."""
    ConfigStore.instance().store(group="trainer", name="hybridnet", node=HybridNetTrainerConfig)


register_configs()


@contextmanager
def own_groups() -> Iterator[None]:
    """Compose the package's configs with torchrl's ConfigStore entries of the package's
    groups but ``trainer`` set aside.

    torchrl stores ``env/gym``, ``logger/csv``, ``logger/wandb``... (its own env and logger
    classes). Hydra would validate the package's ``logger/csv.yaml`` and ``logger/wandb.yaml``
    (backends of :class:`~hybridnet_rl.trainers.loggers.TrainingLogger`) against torchrl's
    same-named entries ("automatic schema matching") and fail, and list torchrl's envs as
    options of ``env=``, which this project cannot run. ``trainer`` keeps torchrl's entries
    beside ``trainer/hybridnet`` (choosing one is refused by
    :func:`check_entry`). Everything is put back afterwards, so torchrl's configs stay usable.
    """
    repo = ConfigStore.instance().repo
    aside = {group: repo.pop(group) for group in GROUPS if group != "trainer" and group in repo}
    try:
        yield
    finally:
        repo.update(aside)


def run_config(cfg: DictConfig) -> DictConfig:
    """The run config of a composed config: its ``trainer`` node without :data:`ENTRY_KEYS`.

    Raises:
        ConfigError: the trainer node names another factory or lets Hydra build its nodes.
    """
    check_entry(cfg)
    out = OmegaConf.to_container(cfg, resolve=False)
    out["trainer"] = {k: v for k, v in out["trainer"].items() if k not in ENTRY_KEYS}
    return OmegaConf.create(out)


def check_entry(cfg: DictConfig) -> None:
    """Refuse a ``trainer`` node that would make Hydra call anything but :data:`FACTORY`."""
    node = cfg.get("trainer")
    if not isinstance(node, DictConfig):
        raise ConfigError(f"trainer={node}: must be a config group (a mapping)")
    target = node.get("_target_")
    if target != FACTORY:
        raise ConfigError(
            f"trainer._target_={target}: not allowed; the trainer is built by {FACTORY}"
        )
    if node.get("_recursive_") is not False:
        raise ConfigError(
            f"trainer._recursive_={node.get('_recursive_')}: must be false (the factory builds "
            "the nodes after checking them)"
        )
    for key in ("_args_", "_partial_", "_convert_"):
        if key in node:
            raise ConfigError(f"trainer.{key}={node.get(key)}: not allowed here")


def entry_config(run: DictConfig, **extra) -> DictConfig:
    """The config torchrl's ``instantiate_trainer`` builds ``run`` from (``extra``:
    ``resume``, ``wandb_id``)."""
    out = OmegaConf.to_container(run, resolve=False)
    linked = {key: f"${{{key}}}" for key in LINKED}
    out["trainer"] = {**out["trainer"], **linked, **extra}
    out["trainer"].update(_target_=FACTORY, _recursive_=False)
    return OmegaConf.create(out)
