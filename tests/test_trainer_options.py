"""``TrainerOptions``: each trainer option named in one place, checked once; a run checks its
config once and reads its label sets and init checkpoint once."""

from __future__ import annotations

import dataclasses
import inspect
from collections import Counter
from pathlib import Path

import pytest
from hydra.errors import InstantiationException
from omegaconf import OmegaConf
from torchrl.trainers.algorithms.configs import instantiate_trainer

from hybridnet_rl import checkpoints
from hybridnet_rl.cli import main
from hybridnet_rl.configs import CONFIG_DIR
from hybridnet_rl.labels import LabelSet
from hybridnet_rl.trainers import BASELINES, HybridNetTrainer, schema
from hybridnet_rl.trainers.build import compose_config, prechecked
from hybridnet_rl.trainers.config import HybridNetTrainerConfig, entry_config
from hybridnet_rl.trainers.options import BASELINE_DEFAULTS, TrainerOptions
from hybridnet_rl.value_rules import ConfigError
from tests.algorithm_runs import make_labels
from tests.test_trainer import TINY_NET, tiny_env

CI = ["experiment=ci", "logger=none", "trainer.validation.optimum=false"]
NAMES = TrainerOptions.names()


def test_the_options_are_the_only_place_a_trainer_key_is_named():
    trainer = compose_config(CI).trainer
    assert list(trainer) == [*NAMES, "validation"]
    fields = {f.name: f for f in dataclasses.fields(HybridNetTrainerConfig)}
    for item in dataclasses.fields(TrainerOptions):
        config_field = fields[item.name]
        assert config_field.default == item.default
        assert config_field.default_factory == item.default_factory
    # default.yaml: the defaults list and the validator's node, no option
    default = OmegaConf.load(CONFIG_DIR / "trainer" / "default.yaml")
    assert set(default) == {"defaults", "validation"}
    # the trainer takes the options (as TrainerOptions or keywords), with no defaults of its own
    assert not set(inspect.signature(HybridNetTrainer).parameters) & set(NAMES)
    assert all(TrainerOptions.doc(name) for name in NAMES)


def test_the_baseline_defaults_are_the_baselines_own():
    for name, options in BASELINE_DEFAULTS.items():
        params = inspect.signature(BASELINES[name]).parameters
        assert options == {key: params[key].default for key in options}


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"steps": -1}, "trainer.steps=-1: must be >= 0"),
        ({"num_problems": 1.5}, "trainer.num_problems=1.5: must be an integer"),
        ({"lr": 0}, "trainer.lr=0: must be a finite number > 0.0"),
        ({"gamma": 2}, r"trainer.gamma=2: must be a number in \[0.0, 1.0\]"),
        ({"progress": "yes"}, "trainer.progress=yes: must be true or false"),
        ({"baseline": "foo"}, "trainer.baseline=foo: must be one of"),
        ({"objective": "imitation"}, "trainer.labels=null: trainer.objective=imitation fits"),
        ({"search": {"iterations": 1, "neighbours": 2}}, "trainer.search=.*not trainer.objective"),
        (
            {"num_problems": 3, "num_blocks": 2},
            "trainer.num_blocks=2: num_blocks must be >= 1 and divide num_problems=3",
        ),
    ],
)
def test_bad_options_are_one_line_naming_the_key(options, message):
    with pytest.raises(ConfigError, match=message) as err:
        TrainerOptions(**options)
    assert "\n" not in str(err.value)
    # the keyword call style of the trainer is checked by the same dataclass
    with pytest.raises(ConfigError, match=message):
        HybridNetTrainer(None, None, **options)


def test_the_trainer_takes_options_or_keywords_not_both(tmp_path):
    from hybridnet_rl.policies import HybridNetPolicy

    env, policy = tiny_env(), HybridNetPolicy(**TINY_NET)
    keywords = dict(num_problems=2, num_samples=2, steps=1, progress=False)
    trainer = HybridNetTrainer(policy, env, num_blocks=2, out_dir=tmp_path, **keywords)
    assert trainer.options == TrainerOptions(num_blocks=2, **keywords)
    assert trainer.steps == 1 and trainer.num_problems == 2
    with pytest.raises(TypeError, match="options given twice"):
        HybridNetTrainer(policy, env, TrainerOptions(), steps=3)
    with pytest.raises(TypeError, match="no_such_option"):
        HybridNetTrainer(policy, env, no_such_option=1)


def test_print_config_shows_every_option_with_its_value_and_doc(capsys):
    assert main(["train", *CI, "--print-config"]) == 0
    lines = capsys.readouterr().out.splitlines()
    lines = lines[lines.index("trainer:") : lines.index("logger:")]
    for name in NAMES:
        line = next(line for line in lines if line.startswith(f"  {name}:"))
        assert f"# {TrainerOptions.doc(name)[:20]}" in line, line


def _count_calls(monkeypatch, owner, name: str, counts: Counter, key) -> None:
    original = getattr(owner, name)

    def counted(*args, **kwargs):
        counts[key(*args, **kwargs)] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, counted)


def test_a_run_checks_once_and_reads_its_labels_and_init_checkpoint_once(tmp_path, monkeypatch):
    labels = make_labels(tmp_path / "labels")
    run = OmegaConf.to_container(compose_config(CI), resolve=True)
    policy = schema.build_node(run["policy"], "policy")
    init = checkpoints.save_policy(policy, tmp_path / "init.pt")
    counts = Counter()
    _count_calls(monkeypatch, TrainerOptions, "__post_init__", counts, lambda *a: "options")
    top = lambda tree, path="": "config" if not path else "nested"  # noqa: E731 (recursive)
    _count_calls(monkeypatch, schema, "check_targets", counts, top)
    _count_calls(monkeypatch, LabelSet, "__init__", counts, lambda s, f, *a, **k: Path(f))
    _count_calls(monkeypatch, checkpoints, "read_checkpoint", counts, lambda p: Path(p).resolve())
    argv = [*CI, "algorithm=imitation", f"trainer.labels=[{labels},{labels}]"]
    argv += [f"trainer.init_checkpoint={init}", "trainer.steps=1", f"out_dir={tmp_path / 'run'}"]
    assert main(["train", *argv, "--no-progress"]) == 0
    assert counts["options"] == 1 and counts["config"] == 1, counts
    assert counts[labels] == 2, counts  # the list names the folder twice: each entry read once
    assert counts[init.resolve()] == 1, counts


def test_the_factory_checks_a_config_it_was_not_handed_a_check_of(tmp_path):
    run = compose_config([*CI, f"out_dir={tmp_path}", "name=t"])
    checked = schema.check_config(OmegaConf.to_container(run, resolve=True))
    run.policy = {"_target_": "builtins.open", "file": str(tmp_path / "created"), "mode": "w"}
    with prechecked(checked), pytest.raises(InstantiationException, match="builtins.open"):
        instantiate_trainer(entry_config(run))
    assert not (tmp_path / "created").exists()
