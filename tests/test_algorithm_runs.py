"""Every training algorithm trains bit for bit as recorded (``tests/algorithm_runs.py``): the
same losses per step and the same final weights on short fixed-seed ``experiment=ci`` runs."""

from __future__ import annotations

import json

import pytest

from tests.algorithm_runs import FIXTURE, RUNS, SAME_AS, make_labels, run

#: The runs of the default test session (the others are slow).
FAST = ("reinforce", "imitation")


@pytest.fixture(scope="module")
def labels(tmp_path_factory):
    return make_labels(tmp_path_factory.mktemp("algorithm-labels") / "set")


@pytest.mark.parametrize(
    "name",
    [n if n in FAST else pytest.param(n, marks=pytest.mark.slow) for n in RUNS],
)
def test_training_run_matches_recorded(name, labels, tmp_path):
    recorded = json.loads(FIXTURE.read_text())[name]
    got = run(name, tmp_path / name, labels if "imitation" == name else None)
    assert got["losses"] == recorded["losses"]
    assert got["weights"] == recorded["weights"]


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.slow) if "self" in n else n for n in sorted(SAME_AS)],
)
def test_algorithm_group_trains_as_the_objective_key(name, labels, tmp_path):
    """``algorithm=NAME`` trains bit for bit as the recorded run of the same objective."""
    recorded = json.loads(FIXTURE.read_text())[SAME_AS[name][1]]
    got = run(name, tmp_path / name, labels)
    assert got == recorded


@pytest.mark.parametrize(
    "overrides, message",
    [
        ([], r"trainer: learning_reinforce trains a policy with policy.learning_features"),
        (
            ["policy.learning_features=true", "trainer.gamma=0.99"],
            r"trainer: learning_reinforce needs gamma=1.0, got 0.99",
        ),
    ],
)
def test_learning_reinforce_refuses_what_it_cannot_train(overrides, message, tmp_path):
    from hybridnet_rl.trainers.build import build_trainer, compose_config
    from hybridnet_rl.trainers.schema import ConfigError

    cfg = compose_config(
        ["experiment=ci", "logger=none", "algorithm=learning_reinforce", *overrides]
    )
    with pytest.raises(ConfigError, match=message):
        build_trainer(cfg, tmp_path)
