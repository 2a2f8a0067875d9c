import math

import pytest
import torch

from hybridnet_rl import metrics
from hybridnet_rl.outcomes import OUTCOMES, SolverStatus, classify


@pytest.fixture
def runs():
    makespan = torch.tensor([[100.0, 90.0], [50.0, 60.0], [0.0, 0.0]])
    feasible = torch.tensor([[True, True], [False, True], [False, False]])
    horizon = torch.tensor([[500.0], [400.0], [300.0]])
    return makespan, feasible, horizon


def test_adjusted_makespan_counts_horizon_for_infeasible(runs):
    makespan, feasible, horizon = runs
    assert metrics.adjusted_makespan(makespan, feasible, horizon) == pytest.approx(
        (100 + 90 + 400 + 60 + 300 + 300) / 6
    )
    assert metrics.feasibility_pct(feasible) == pytest.approx(50.0)
    assert metrics.feasible_makespan(makespan, feasible) == pytest.approx(250 / 3)


def test_stalled_excluded_only_on_request(runs):
    makespan, feasible, horizon = runs
    stalled = torch.tensor([[False], [False], [True]])
    counted = metrics.adjusted_makespan(makespan, feasible, horizon, stalled)
    excluded = metrics.adjusted_makespan(makespan, feasible, horizon, stalled, exclude_stalled=True)
    assert counted == pytest.approx(1250 / 6) and excluded == pytest.approx(650 / 4)
    status = torch.where(stalled, SolverStatus.STALLED, SolverStatus.NONE)
    summary = metrics.summarize(makespan, feasible, horizon, outcome=classify(feasible, status))
    assert summary["adjusted_makespan_excluding_stalls"] == pytest.approx(excluded)
    # a partition: the two failed executions of the stalled problem are stalled, not infeasible
    assert {k: summary[k] for k in OUTCOMES} == {
        "optimal": 0,
        "feasible_unproven": 3,
        "infeasible": 1,
        "stalled": 2,
        "unknown": 0,
    }


def test_gap_and_ceiling(runs):
    makespan, feasible, horizon = runs
    optimum = torch.tensor([[80.0], [50.0], [math.inf]])
    gap = metrics.gap_to_optimum_pct(makespan, feasible, horizon, optimum)
    assert gap == pytest.approx((25 + 12.5 + 700 + 20) / 4)
    solvable = torch.isfinite(optimum)
    assert metrics.feasibility_vs_ceiling_pct(feasible, solvable) == pytest.approx(75.0)
