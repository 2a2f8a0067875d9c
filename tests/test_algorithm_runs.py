"""Every training algorithm trains bit for bit as recorded (``tests/algorithm_runs.py``): the
same losses per step and the same final weights on short fixed-seed ``experiment=ci`` runs."""

from __future__ import annotations

import json

import pytest

from tests.algorithm_runs import FIXTURE, RUNS, make_labels, run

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
