"""``python -m hybridnet_rl.train``: torchrl's config system (``HybridNetTrainerConfig`` in the
ConfigStore, ``instantiate_trainer``) on the package's configs, with the schema's guarantee."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch
from hydra.core.config_store import ConfigStore
from hydra.errors import InstantiationException
from omegaconf import OmegaConf
from torchrl.trainers.algorithms.configs import instantiate_trainer
from torchrl.trainers.algorithms.configs.trainers import TrainerConfig

from hybridnet_rl.trainers import HybridNetTrainer
from hybridnet_rl.trainers.build import compose_config
from hybridnet_rl.trainers.config import (
    FACTORY,
    HybridNetTrainerConfig,
    entry_config,
)

CI = ["experiment=ci", "logger=none", "trainer.validation.optimum=false"]


def run_module(args: list[str], cwd) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_MODE": "offline"}
    return subprocess.run(
        [sys.executable, "-m", "hybridnet_rl.train", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_config_store_holds_the_trainer_config_beside_torchrls():
    compose_config(CI)  # registers it (as does importing hybridnet_rl.trainers.config)
    trainers = ConfigStore.instance().repo["trainer"]
    assert {"hybridnet.yaml", "ppo.yaml", "reinforce.yaml"} <= set(trainers)
    assert issubclass(HybridNetTrainerConfig, TrainerConfig)
    assert OmegaConf.get_type(trainers["hybridnet.yaml"].node) is HybridNetTrainerConfig
    # torchrl's logger configs are back after composing ours (same names, set aside meanwhile)
    assert {"csv.yaml", "wandb.yaml"} <= set(ConfigStore.instance().repo["logger"])


def test_the_composed_trainer_node_is_the_factory_built_without_hydra_recursion():
    cfg = compose_config(CI, entry=True)
    assert OmegaConf.get_type(cfg.trainer) is HybridNetTrainerConfig
    assert cfg.trainer._target_ == FACTORY and cfg.trainer._recursive_ is False
    run = compose_config(CI)  # the run config: what checkpoints store: no instantiation keys in it
    assert "_target_" not in run.trainer and "env" not in run.trainer
    assert run.trainer.steps == 3


def test_instantiate_trainer_builds_a_hybridnet_trainer(tmp_path):
    run = compose_config([*CI, f"out_dir={tmp_path}", "name=t"])
    trainer = instantiate_trainer(entry_config(run))
    assert isinstance(trainer, HybridNetTrainer)
    assert trainer.steps == 3 and trainer.out_dir == tmp_path
    assert trainer.config == OmegaConf.to_container(run, resolve=True)


def test_the_factory_checks_the_schema_itself(tmp_path):
    # instantiate_trainer called directly (not through the entry point) on a tampered node
    marker = tmp_path / "created"
    run = compose_config([*CI, f"out_dir={tmp_path}", "name=t"])
    run.policy = {"_target_": "builtins.open", "file": str(marker), "mode": "w"}
    with pytest.raises(InstantiationException, match="policy._target_=builtins.open"):
        instantiate_trainer(entry_config(run))
    assert not marker.exists()


def test_python_m_train_runs_a_ci_experiment_end_to_end(tmp_path):
    out = tmp_path / "run"
    args = ["experiment=ci", "logger=csv", "trainer.steps=2", f"out_dir={out}"]
    done = run_module([*args, "trainer.validation.optimum=false"], tmp_path)
    assert done.returncode == 0, done.stderr
    assert "done:" in done.stdout
    assert {"policy.pt", "best.pt", "last.pt", "config.yaml"} <= {p.name for p in out.iterdir()}
    assert list((out / "csv").rglob("*.csv"))  # torchrl's CSVLogger wrote the steps
    stored = OmegaConf.load(out / "config.yaml")
    assert stored.trainer.steps == 2 and "_target_" not in stored.trainer
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no Hydra outputs/ folder


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("trainer.steps=-1", "trainer.steps=-1: must be >= 0"),
        ("env=no_such_env", "env/no_such_env"),
        ("trainer._target_=builtins.open", "trainer._target_=builtins.open: not allowed"),
        ("policy._target_=builtins.open", "policy._target_=builtins.open: not one of"),
        ("+resume=elsewhere", "resume=elsewhere: unknown option"),  # torchrl's resume path
    ],
)
def test_bad_or_tampered_overrides_are_one_line_exit_2_before_instantiation(
    override, needle, tmp_path
):
    marker = tmp_path / "created-by-the-target"
    node = override.split(".")[0].lstrip("+")
    extra = [f"+{node}.file={marker}", f"+{node}.mode=w"] if "_target_" in override else []
    done = run_module([*CI, f"out_dir={tmp_path / 'run'}", override, *extra], tmp_path)
    assert done.returncode == 2, done.stderr
    err = done.stderr.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    assert err.startswith("python -m hybridnet_rl.train: error: ") and needle in err, err
    assert not marker.exists() and not (tmp_path / "run").exists()


def test_train_resume_through_the_factory_continues_exactly(tmp_path, monkeypatch):
    from hybridnet_rl.checkpoints import read_policy_state
    from hybridnet_rl.cli import main

    restored = []  # steps are seeded by (seed, step): a fresh 4-step run has the same weights
    original = HybridNetTrainer.restore

    def restore(self, path):
        original(self, path)
        restored.append(self.step)

    monkeypatch.setattr(HybridNetTrainer, "restore", restore)
    base = [*CI, "--no-progress"]
    assert main(["train", *base, f"out_dir={tmp_path / 'full'}", "trainer.steps=4"]) == 0
    assert main(["train", *base, f"out_dir={tmp_path / 'cut'}", "trainer.steps=2"]) == 0
    assert main(["train", "--resume", str(tmp_path / "cut"), "trainer.steps=4"]) == 0
    assert restored == [2]
    full = read_policy_state(tmp_path / "full" / "policy.pt")["state_dict"]
    resumed = read_policy_state(tmp_path / "cut" / "policy.pt")["state_dict"]
    assert all(torch.equal(full[k], resumed[k]) for k in full)
