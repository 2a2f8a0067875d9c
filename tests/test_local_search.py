"""Local search moves, the search itself, and the hybridnet-search method built on it."""

from __future__ import annotations

import json
import math

import pytest
import torch
from tensordict import TensorDict

from hybridnet_rl.cli import main
from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import build_method
from hybridnet_rl.methods.search import PolicySearchSolver
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.schedule import evaluate_schedule, validate_action
from hybridnet_rl.problem.spec import problem_batch
from hybridnet_rl.solvers import SolverStatus, get_solver
from hybridnet_rl.solvers.local_search import (
    MOVES,
    LocalSearch,
    random_moves,
    reassign,
    reinsert,
    swap,
)
from hybridnet_rl.solvers.random import random_schedule


@pytest.fixture(scope="module")
def small_td():
    problems = problem_batch(get_generator("small", seed=3).sample(6))
    return MultiRoundSchedulingEnv(problems=problems, settings=RunSettings(rounds=1)).reset()


def _rows(values: list[list[int]]) -> torch.Tensor:
    return torch.tensor([[[t, a] for t, a in row] for row in values])


def test_reinsert_swap_reassign_on_a_known_list():
    action = _rows([[(0, 0), (1, 1), (2, 0), (3, 1), (-1, -1)]] * 2)
    moved = reinsert(action, torch.tensor([0, 3]), torch.tensor([2, 1]))
    assert moved[0, :, 0].tolist() == [1, 2, 0, 3, -1]
    assert moved[1, :, 0].tolist() == [0, 3, 1, 2, -1]
    assert moved[1, 1].tolist() == [3, 1]  # the task keeps its agent
    swapped = swap(action, torch.tensor([0, 1]), torch.tensor([3, 2]))
    assert swapped[0].tolist() == [[3, 1], [1, 1], [2, 0], [0, 0], [-1, -1]]
    assert swapped[1, :, 0].tolist() == [0, 2, 1, 3, -1]
    given = reassign(action, torch.tensor([2, 0]), torch.tensor([1, 1]))
    assert given[0, 2].tolist() == [2, 1] and given[1, 0].tolist() == [0, 1]
    assert torch.equal(action, _rows([[(0, 0), (1, 1), (2, 0), (3, 1), (-1, -1)]] * 2))


@pytest.mark.parametrize("move", MOVES)
def test_every_move_gives_valid_schedules(small_td, move):
    gen = torch.Generator().manual_seed(0)
    start = random_schedule(small_td, gen)
    weights = tuple(float(m == move) for m in MOVES)
    count = 40
    cand = random_moves(
        start, small_td["task_mask"].sum(-1), small_td["agent_mask"], count, gen, weights
    )
    rep = torch.arange(len(start)).repeat_interleave(count)
    validate_action(small_td[rep], cand.flatten(0, 1))  # raises on a repeated or missing task
    same_tasks = cand[..., 0].sort(-1).values == start[:, None, :, 0].sort(-1).values
    assert same_tasks.all()
    changed = (cand != start[:, None]).flatten(2).any(-1)
    assert changed.float().mean() > 0.5  # moves do move (a reassign may pick the same list)
    if move == "reassign":  # the order stays, exactly one agent changes
        assert torch.equal(cand[..., 0], start[:, None, :, 0].expand_as(cand[..., 0]))
        assert ((cand[..., 1] != start[:, None, :, 1]).sum(-1) == 1).all()
    if move in ("reinsert", "swap"):  # every task keeps its agent
        pairs = cand.flatten(0, 1)
        agent_of = torch.full((len(pairs), pairs.shape[1] + 1), -1)
        agent_of.scatter_(1, pairs[..., 0].clamp(min=-1) % (pairs.shape[1] + 1), pairs[..., 1])
        base = start.repeat_interleave(count, 0)
        base_of = torch.full_like(agent_of, -1)
        base_of.scatter_(1, base[..., 0] % (pairs.shape[1] + 1), base[..., 1])
        assert torch.equal(agent_of, base_of)


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_local_search_never_worse_than_its_input(small_td, semantics):
    gen = torch.Generator().manual_seed(1)
    start = random_schedule(small_td, gen)
    search = LocalSearch(semantics=semantics, neighbours=16, max_iterations=30, patience=10)
    res = search(small_td, start, generator=gen)
    validate_action(small_td, res.action)
    assert (res.key <= res.start_key).all()
    assert (res.key < res.start_key).any()  # random schedules leave room to improve
    # the key is the evaluator's value of the schedule returned
    dur = small_td["estimated_durations"]
    again = evaluate_schedule(small_td, res.action, semantics, durations=dur)
    value = torch.where(again["feasible"], again["makespan"].double(), math.inf)
    feasible = res.key <= small_td["horizon"].double()
    assert torch.equal(feasible, again["feasible"])
    assert torch.allclose(value[feasible], res.key[feasible])
    assert res.evaluated > len(start) and res.schedules_per_s > 0


def test_local_search_keeps_an_optimal_schedule(small_td):
    cpsat = get_solver("cpsat", time_limit=5.0).solve(small_td)
    optimal = cpsat["solver_status"] == SolverStatus.OPTIMAL
    res = LocalSearch(neighbours=8, max_iterations=5)(small_td, cpsat["action"])
    assert torch.equal(res.key[optimal], res.start_key[optimal])


def _values(result) -> torch.Tensor:
    return torch.where(result.feasible, result.makespan.double(), result.horizon.double())


@pytest.mark.parametrize("cpsat", [True, False])
def test_search_method_never_worse_than_edf(cpsat):
    problems = problem_batch(get_generator("medium", seed=5).sample(5))
    settings = RunSettings(rounds=1, seed=0)
    edf = run_method(build_method("edf", settings), problems, settings, progress=False)
    method = build_method(
        "hybridnet-search",
        settings,
        samples=4,
        checkpoint="hybridnet-small",
        time_limit=0.3,
        cpsat=cpsat,
    )
    mine = run_method(method, problems, settings, progress=False)
    assert (_values(mine) <= _values(edf)).all()
    assert (mine.runtime_s < 0.3 + 0.5).all()  # the budget, plus CP-SAT's overrun
    status = mine.solver_status
    assert torch.isin(status, torch.tensor([0, 1, 2, 3])).all()
    assert not (mine.feasible & (status == SolverStatus.INFEASIBLE)).any()
    stats = method.stats[-1]
    assert sum(stats[f"from {s}"] for s in ("policy", "edf", "local search", "cp-sat")) == 5


@pytest.mark.parametrize("min_tasks", [0, 10])
@pytest.mark.parametrize("lns_share", [0.0, 0.6, 1.0])
def test_cpsat_step_splits_its_time(small_td, monkeypatch, lns_share, min_tasks):
    """Complete search first (all the time where the start is infeasible or the problem has
    fewer than ``lns_min_tasks`` tasks), then the neighbourhood search alone, with what is
    left, where the complete one proved nothing."""
    solver = PolicySearchSolver(
        samples=0, time_limit=1.0, lns_share=lns_share, lns_min_tasks=min_tasks
    )
    calls = []

    def fake_cpsat(td, hint, limit, lns_only=False):
        ids = td["problem_index"].tolist()
        calls.append((tuple(ids), round(limit, 6), lns_only))
        status = [SolverStatus.OPTIMAL if i == 2 else SolverStatus.FEASIBLE for i in ids]
        return TensorDict(
            {
                "action": hint,
                "solver_status": torch.tensor(status, dtype=torch.int64),
                "solver_bound": torch.full((len(ids),), float("nan")),
                "solve_time": torch.full((len(ids),), limit),
            },
            batch_size=[len(ids)],
        )

    monkeypatch.setattr(solver, "_cpsat", fake_cpsat)
    horizon = small_td["horizon"].double()
    key = torch.where(torch.arange(6) < 2, horizon + 1, horizon / 2)  # 0, 1 infeasible
    best = {"action": random_schedule(small_td), "key": key, "source": torch.zeros(6).long()}
    solver._cpsat_steps(small_td, solver.search.plan(small_td), best, 1.0)
    tasks = small_td["task_mask"].sum(-1).tolist()
    assert tasks == [11, 9, 9, 9, 9, 11]  # problem 5 alone reaches 10 tasks among 2-5
    split = (2, 3, 4, 5) if min_tasks == 0 else (5,)
    expected = [(tuple(i for i in range(6) if i not in split), 1.0, False)]
    if lns_share < 1:
        expected.append((split, round(1 - lns_share, 6), False))
    if lns_share > 0:
        unproven = [i for i in split if i != 2 or lns_share == 1]  # 2: proven when searched
        expected += [((i,), round(lns_share, 6), True) for i in unproven]
    assert calls == expected


def test_search_method_refuses_bad_time_limits():
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="time_limit"):
            PolicySearchSolver(time_limit=bad, samples=0)
    with pytest.raises(ValueError, match="lns_min_tasks"):
        PolicySearchSolver(lns_min_tasks=-1, samples=0)


def test_solve_cli_runs_hybridnet_search(tmp_path, capsys):
    out = tmp_path / "r.json"
    argv = ["solve", "--method", "hybridnet-search", "--generate", "small:3", "--rounds", "1"]
    argv += ["--time-limit", "0.2", "--samples", "2", "--checkpoint", "hybridnet-small"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    records = json.loads(out.read_text())["problems"]
    assert len(records) == 3 and all(r["schedule"] for r in records if r["makespan"])
    assert json.loads(out.read_text())["settings"]["time_limit"] == 0.2
