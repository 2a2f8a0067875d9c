"""Solver interface, EDF, the genetic algorithm and random schedules."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
import torch

from hybridnet_rl.envs import RunSettings
from hybridnet_rl.metrics import execution_value
from hybridnet_rl.problem.generator import ProblemGenerator
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.schedule import evaluate_schedule, validate_action
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from hybridnet_rl.solvers import (
    SOLVERS,
    SolverStatus,
    edf_schedule,
    effective_deadline,
    get_solver,
    random_schedule,
)
from hybridnet_rl.solvers.genetic import mutate_allocation, mutate_order
from tests.conftest import random_spec

FAST = {"edf": {}, "random": {}, "genetic": {"generations": 2}, "cpsat": {"time_limit": 5.0}}


def mixed_batch():
    """Shared problems of two sizes plus random ones with 3 agents, padded together."""
    rng = np.random.default_rng(0)
    specs = load_data("paper:small", limit=4) + load_data("paper:medium", limit=2)
    specs += [random_spec(rng, n, 3, name=f"r{n}") for n in (1, 5, 7)]
    return problem_batch(specs)


def value(td, action, semantics="exact"):
    res = evaluate_schedule(td, action, semantics)
    return execution_value(res["makespan"], res["feasible"], td["horizon"])


def test_registry():
    assert {"edf", "genetic", "cpsat", "random", "edf-reference"} <= set(SOLVERS)
    with pytest.raises(KeyError, match="unknown solver"):
        get_solver("nope")


@pytest.mark.parametrize("name", sorted(FAST))
def test_complete_valid_schedules(name):
    td = mixed_batch()
    out = get_solver(name, **FAST[name])(td.clone())
    action = out["action"]
    assert action.dtype == torch.int64
    validate_action(td, action)  # every real task once, real agents only, padding -1 at the end
    assert action[..., 1].max() < 4 and (action[6:, :, 1] < 3).all()  # random ones: 3 agents
    for key in ("solver_status", "solver_bound", "solve_time"):
        assert out[key].shape == (len(td),)


def test_generated_problems():
    td = ProblemGenerator(num_tasks=(6, 9), seed=3)(8)
    for name in ("edf", "genetic", "random"):
        validate_action(td, get_solver(name, **FAST[name])(td.clone())["action"])


def test_bad_input():
    td = mixed_batch()
    with pytest.raises(KeyError, match="lacks"):
        get_solver("edf")(td.exclude("wait_mask"))
    bad = td.clone()
    bad["estimated_durations"][0, 0, 0] = 0.0
    with pytest.raises(ValueError, match="positive"):
        get_solver("edf")(bad)


def test_effective_deadline_propagates_through_waits():
    # 2 waits on 1 (gap 3), 1 waits on 0 (gap 2); only task 2 has a deadline (30).
    dur = torch.tensor([[[5.0, 9.0], [4.0, 6.0], [10.0, 7.0], [1.0, 1.0]]])
    deadline = torch.tensor([[math.inf, math.inf, 30.0, math.inf]])
    wait = torch.zeros(1, 4, 4)
    wait[0, 2, 1], wait[0, 1, 0] = 3.0, 2.0
    lf = effective_deadline(dur, deadline, wait, wait != 0, torch.ones(1, 2, dtype=torch.bool))
    # lf_2 = 30, lf_1 = 30 - 7 - 3 = 20, lf_0 = 20 - 4 - 2 = 14, task 3 unconstrained
    assert lf.tolist() == [[14.0, 20.0, 30.0, math.inf]]


def test_edf_hand_example():
    # Task 1 has the earliest deadline and goes first, on the agent finishing it first (agent 1);
    # task 0 then finishes earliest on agent 0; task 2 waits 5 after task 1.
    spec = ProblemSpec(
        durations=np.array([[10.0, 12.0], [8.0, 3.0], [4.0, 4.0]]),
        deadline=np.array([np.inf, 5.0, np.inf]),
        waits=np.array([[2, 1, 5.0]]),
    )
    td = problem_batch([spec])
    plan = edf_schedule(td, td["durations"])
    assert plan["action"][0].tolist() == [[1, 1], [0, 0], [2, 1]]
    assert plan["finish_time"][0].tolist() == [10.0, 3.0, 12.0]


def test_edf_plan_matches_evaluator_and_never_stalls():
    td = mixed_batch()
    # cyclic waits: no order satisfies them, EDF must still return a complete schedule
    td["wait_mask"][0, 0, 1] = td["wait_mask"][0, 1, 0] = True
    plan = edf_schedule(td, td["durations"])
    validate_action(td, plan["action"])
    res = evaluate_schedule(td, plan["action"], "exact")
    assert res["failure"][0] == 1  # the cycle
    ok = torch.arange(len(td)) > 0
    torch.testing.assert_close(res["finish_time"][ok], plan["finish_time"][ok], equal_nan=True)


def test_edf_beats_random():
    td = problem_batch(load_data("paper:small", limit=40))
    edf = value(td, get_solver("edf")(td.clone())["action"]).mean()
    gen = torch.Generator().manual_seed(0)
    rand = torch.stack([value(td, random_schedule(td, gen)) for _ in range(5)]).mean()
    assert edf < rand


def test_random_is_seeded_and_uniform():
    td = problem_batch([ProblemSpec(durations=np.ones((3, 2)))] * 3000)
    a = random_schedule(td, torch.Generator().manual_seed(1))
    b = random_schedule(td, torch.Generator().manual_seed(1))
    assert torch.equal(a, b)
    validate_action(td, a)
    counts = Counter(tuple(row) for row in a[..., 0].tolist())
    assert len(counts) == 6 and min(counts.values()) > 400  # 500 expected per permutation
    assert abs(a[..., 1].float().mean().item() - 0.5) < 0.02
    solver = get_solver("random", RunSettings(seed=4))
    first = solver(td[:5].clone())["action"]
    assert torch.equal(get_solver("random", RunSettings(seed=4))(td[:5].clone())["action"], first)


def test_mutations_keep_every_task():
    td = mixed_batch()
    action = edf_schedule(td, td["durations"])["action"]
    n_real, gen = td["task_mask"].sum(1), torch.Generator().manual_seed(0)
    moved = mutate_allocation(action, n_real, td["agent_mask"], gen)
    validate_action(td, moved)
    assert torch.equal(moved[..., 0], action[..., 0])
    changed = (moved[..., 1] != action[..., 1]).sum(1)
    assert changed.tolist() == [1] * len(td)  # every problem has >= 2 agents
    swapped = mutate_order(action, n_real, gen)
    validate_action(td, swapped)
    diff = (swapped != action).any(-1).sum(1)
    assert (diff[n_real > 1] == 2).all() and (diff[n_real == 1] == 0).all()


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_genetic_reproducible_and_no_worse_than_edf(semantics):
    td = problem_batch(load_data("paper:small", limit=24))
    ga = get_solver("genetic", RunSettings(semantics=semantics, seed=7), generations=4)
    out = ga(td.clone())
    again = get_solver("genetic", RunSettings(semantics=semantics, seed=7), generations=4)(
        td.clone()
    )
    assert torch.equal(out["action"], again["action"])
    validate_action(td, out["action"])
    ga_val = value(td, out["action"], semantics)
    edf_val = value(td, edf_schedule(td, td["durations"])["action"], semantics)
    assert (ga_val <= edf_val).all() and (ga_val < edf_val).any()
    feasible = ga_val < td["horizon"]
    expected = torch.where(feasible, int(SolverStatus.FEASIBLE), int(SolverStatus.UNKNOWN))
    assert torch.equal(out["solver_status"], expected)


def test_genetic_moves_tasks_between_agents():
    # EDF: task 0 -> agent 0, task 1 -> agent 1, task 2 -> agent 0 (finish 30). The optimum (22)
    # moves task 0 to agent 1, which the reference GA's operators could never do.
    spec = ProblemSpec(durations=np.array([[10.0, 11.0], [10.0, 11.0], [20.0, 40.0]]))
    td = problem_batch([spec])
    edf = edf_schedule(td, td["durations"])["action"]
    assert edf[0].tolist() == [[0, 0], [1, 1], [2, 0]]
    assert value(td, edf).item() == 30.0
    out = get_solver("genetic", generations=3)(td.clone())
    assert value(td, out["action"]).item() == 22.0
    assert sorted(out["action"][0, :, 1].tolist()) == [0, 1, 1]
