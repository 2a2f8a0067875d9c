"""Every shipped checkpoint records the training config of its recipe
(``hybridnet_rl/configs/experiment/<name>.yaml``), so ``hybridnet-rl train experiment=<name>``
reruns what was shipped."""

from __future__ import annotations

import copy

import pytest
from omegaconf import OmegaConf

from hybridnet_rl.checkpoints import CHECKPOINT_DIR, read_checkpoint, shipped_checkpoints
from hybridnet_rl.envs import RETIRED_ENV_OPTIONS
from hybridnet_rl.paper import DEFAULT_CHECKPOINTS
from hybridnet_rl.policies import RETIRED_CONFIG_KEYS, current_config
from hybridnet_rl.trainers.build import compose_config
from hybridnet_rl.trainers.schema import RETIRED_TARGETS

SHIPPED = shipped_checkpoints()
#: Where a run wrote, whether it drew a progress bar and on which device it ran do not change
#: what it trains (the shipped files predate ``trainer.device``; they all ran on the CPU).
RUN_ONLY = ("out_dir", "name")
TRAINER_RUN_ONLY = ("progress", "device")
#: Trainer keys added after some files were shipped -> what those runs trained with.
TRAINER_ADDED = {"labels": None, "search": None, "num_blocks": 1}


def _current_policy_config(policy: dict, semantics: str) -> dict:
    """A recorded policy config in today's shape (``current_config``: retired keys dropped,
    keys added since filled with what those runs trained with); the one retired key,
    ``semantics``, was always a copy of ``env.semantics`` (it is read from the run's settings
    now)."""
    for key in RETIRED_CONFIG_KEYS:
        assert policy.get(key, semantics) == semantics, f"policy.{key} differs from env.{key}"
    return current_config(policy)


def _current_shape(config: dict) -> dict:
    """A recorded train_config in today's shape. Retired env options must hold the value that
    is now the only behaviour, so the recipe still trains exactly what was recorded."""
    config = copy.deepcopy(config)
    env = config["env"]
    for key, value in RETIRED_ENV_OPTIONS.items():
        assert env.pop(key, value) == value, f"env.{key} recorded a behaviour that was removed"
    config["policy"] = _current_policy_config(config["policy"], env["semantics"])
    target = env["generator"]["_target_"]
    env["generator"]["_target_"] = RETIRED_TARGETS.get(target, target)
    return config


def _training_keys(config: dict) -> dict:
    config = {k: v for k, v in config.items() if k not in RUN_ONLY}
    config["trainer"] = {
        k: v
        for k, v in config["trainer"].items()
        if k not in TRAINER_RUN_ONLY and not (k in TRAINER_ADDED and v == TRAINER_ADDED[k])
    }
    # A null generator key means "the preset's value", the same as a config without the key
    # (checkpoints older than the documented num_tasks/num_robots/num_humans keys).
    generator = config["env"]["generator"]
    config["env"] = {
        **config["env"],
        "generator": {k: v for k, v in generator.items() if v is not None},
    }
    return config


def test_every_checkpoint_is_shipped_with_a_recipe():
    assert SHIPPED, f"no checkpoints in {CHECKPOINT_DIR}"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_checkpoint_matches_its_recipe(name: str):
    state = read_checkpoint(CHECKPOINT_DIR / f"{name}.pt")  # verifies its checksum
    assert "train_config" in state, f"{name}.pt does not record how it was trained"
    recipe = OmegaConf.to_container(compose_config([f"experiment={name}"]), resolve=True)
    recorded = _current_shape(state["train_config"])
    assert _training_keys(recorded) == _training_keys(recipe)
    policy = _current_policy_config(state["config"], recorded["env"]["semantics"])
    assert policy == {k: v for k, v in recipe["policy"].items() if k != "_target_"}, (
        "the policy config differs from the recipe's"
    )


@pytest.mark.parametrize("key", sorted(DEFAULT_CHECKPOINTS))
def test_default_paper_checkpoints_are_shipped(key: str):
    assert DEFAULT_CHECKPOINTS[key] in SHIPPED, f"{key} names no shipped checkpoint"
