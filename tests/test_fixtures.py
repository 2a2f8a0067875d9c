"""The recorded fixtures (``tests/data/fixtures.json``, see :mod:`tests.fixture_runs`) still come
out exactly: every solver's and shipped checkpoint's schedules, log-probabilities and results
JSON (all but run times) on a few small fixed problems."""

from __future__ import annotations

import json

import pytest

from tests import fixture_runs

RECORDED = json.loads(fixture_runs.FIXTURE_FILE.read_text())
#: Cases of the default run (one per solver and setting kind, a few checkpoints); the rest slow.
DEFAULT = {
    "solve/edf/exact/small",
    "solve/edf/reference/paper",
    "solve/edf-reference/reference/mix",
    "solve/genetic/exact/mix",
    "solve/random/stochastic/paper",
    "solve/cpsat/exact/small",
    "solve/cpsat/reference/paper",
    "solve/cpsat-edf/exact/paper",
    "solve/hybridnet-search/reference/paper",
    "solve/hybridnet/exact/paper",
    "solve/hetgat-small-batch-mean/reference/paper",
    "solve/hybridnet-dynamic/exact/paper",
}
CASES = {**fixture_runs.solver_cases(), **fixture_runs.policy_cases()}


def _params():
    for name in sorted(CASES):
        marks = () if name in DEFAULT else (pytest.mark.slow,)
        yield pytest.param(name, id=name, marks=marks)


def test_every_case_is_recorded():
    assert set(RECORDED) == {*CASES, "benchmark", "decode"}


@pytest.mark.parametrize("name", list(_params()))
def test_solve_case(name):
    assert fixture_runs._cli(CASES[name]) == RECORDED[name]


def test_decode_schedules_and_log_probs():
    assert fixture_runs.decode_records() == RECORDED["decode"]


@pytest.mark.slow
def test_benchmark_case():
    assert fixture_runs._benchmark() == RECORDED["benchmark"]
