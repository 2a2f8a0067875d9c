"""The reference EDF dispatcher (docs/reference-semantics.md §7.1): behaviour, published numbers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hybridnet_rl.metrics import adjusted_makespan
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.schedule import evaluate_schedule, validate_action
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from hybridnet_rl.solvers import SolverStatus, get_solver
from hybridnet_rl.solvers.edf_reference import Outcome, dispatch, static_problems


def _load(name: str, ids: list[int]) -> list[ProblemSpec]:
    return [load_data(f"paper:{name}/problem_{i:04d}")[0] for i in ids]


def _evaluate(td):
    return evaluate_schedule(td, td["action"], semantics="reference", restrict_same_time=True)


def _solve(specs: list[ProblemSpec]):
    td = get_solver("edf-reference")(problem_batch(specs))
    return td, _evaluate(td)


def test_hand_worked_choices():
    # Agent means: 20 vs 12.5 -> agent 1 first; its rSTN finishes 20 vs 5 -> task 1. Agent 0 is
    # still free at t = 0 and task 0 may start at 0 -> (0, 0).
    spec = ProblemSpec(durations=np.array([[10.0, 20.0], [30.0, 5.0]]), horizon=100.0)
    td, res = _solve([spec])
    assert td["action"][0].tolist() == [[1, 1], [0, 0]]
    assert td["solver_status"].tolist() == [int(SolverStatus.NONE)]
    assert bool(res["feasible"][0]) and float(res["makespan"][0]) == 10.0


def test_wait_orders_tasks_and_clock_waits_for_the_agent():
    # One agent; task 0 must start 3 after task 1 ends. Task 1 goes first (smaller rSTN finish),
    # and task 0 becomes valid only once its earliest start f_1 + 3 = 7 is reached.
    spec = ProblemSpec(
        durations=np.array([[2.0], [4.0]]), waits=np.array([[0, 1, 3.0]]), horizon=50.0
    )
    td, res = _solve([spec])
    assert td["action"][0].tolist() == [[1, 0], [0, 0]]
    assert res["start_time"][0].tolist() == [7.0, 0.0]


def test_stall_on_impossible_deadline_is_completed_on_worst_agent():
    spec = ProblemSpec(
        durations=np.array([[10.0, 20.0], [5.0, 6.0]]),
        deadline=np.array([8.0, np.inf]),
        horizon=100.0,
    )
    (problem,) = static_problems(problem_batch([spec]), "durations")
    result = dispatch(problem)
    assert result.outcome is Outcome.STALLED and result.pairs == []
    assert result.schedule == [(0, 1), (1, 1)]  # agent 1 has the larger total (26 vs 15)


@pytest.mark.parametrize("problem_id", [4, 40])
def test_known_edf_specific_stalls(problem_id):
    # docs/reference-semantics.md §7.1: small problems 4 and 40 stall, not provably infeasible.
    (spec,) = _load("small", [problem_id])
    (problem,) = static_problems(problem_batch([spec]), "durations")
    result = dispatch(problem)
    assert result.outcome is Outcome.STALLED and result.pairs == []
    td, res = _solve([spec])
    assert td["solver_status"].tolist() == [int(SolverStatus.STALLED)]
    assert not bool(res["feasible"][0])


def test_batch_output_is_valid_and_agrees_with_evaluator():
    # Mixed sizes (small and medium) exercise padding; problem 1 is feasible (§1.4).
    specs = _load("small", [1, 2, 3, 4, 5, 6, 7, 8]) + _load("medium", [1, 3, 5])
    td, res = _solve(specs)
    validate_action(td, td["action"])
    sizes = td["task_mask"].sum(-1)
    assert ((td["action"] >= 0).all(-1).sum(-1) == sizes).all()
    assert (td["solve_time"] >= 0).all()
    assert bool(res["feasible"][0])
    for idx, problem in enumerate(static_problems(td, "estimated_durations")):
        result = dispatch(problem)
        stalled = result.outcome is Outcome.STALLED
        assert int(td["solver_status"][idx]) == (SolverStatus.STALLED if stalled else 0)
        assert bool(res["feasible"][idx]) == (result.outcome is Outcome.DONE)
        if result.outcome is Outcome.DONE:
            assert float(res["makespan"][idx]) == result.makespan
        elif result.outcome is Outcome.INFEASIBLE:
            # The evaluator stops at the very pair the dispatcher's own step rejected.
            assert int(res["num_executed"][idx]) == len(result.pairs) - 1
        # Restrict-same-time: the executed prefix starts in list order.
        order = td["action"][idx, :, 0]
        starts = res["start_time"][idx, order[order >= 0]]
        starts = starts[~starts.isnan()]
        assert (starts[1:] >= starts[:-1]).all()


def test_skipping_idle_ticks_equals_ticking():
    specs = _load("small", list(range(11, 31)))
    for problem in static_problems(problem_batch(specs), "durations"):
        fast, slow = dispatch(problem), dispatch(problem, skip_idle=False)
        assert (fast.pairs, fast.outcome, fast.makespan) == (
            slow.pairs,
            slow.outcome,
            slow.makespan,
        )


# Published EDF results (docs/reference-semantics.md §7.1, §8):
# (feasible, infeasible, stalled, adjusted makespan without stalls, with stalls as horizon).
PUBLISHED = {
    "small": (146, 21, 33, 239.31, 312.57),
    "medium": (30, 101, 69, 1109.85, 1186.76),
}


# Medium takes ~6 s, nearly all of it in the shared evaluator's 200 x 22 prefixes.
@pytest.mark.parametrize("name", ["small", pytest.param("medium", marks=pytest.mark.slow)])
def test_reproduces_published_counts_and_makespans(name):
    td = get_solver("edf-reference")(problem_batch(load_data(f"paper:{name}")))
    res = _evaluate(td)
    stalled = td["solver_status"] == SolverStatus.STALLED
    feasible = res["feasible"]
    counts = (int(feasible.sum()), int((~feasible & ~stalled).sum()), int(stalled.sum()))
    assert not (feasible & stalled).any()
    args = (res["makespan"], feasible, td["horizon"], stalled)
    excluded = adjusted_makespan(*args, exclude_stalled=True)
    counted = adjusted_makespan(*args)
    assert (*counts, round(excluded, 2), round(counted, 2)) == PUBLISHED[name]
    assert torch.isfinite(td["solve_time"]).all()
