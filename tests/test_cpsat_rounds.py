"""cpsat-rounds and cpsat-rolling: the joint optimum against brute-force enumeration of every
sequence of schedules, each scored by the environment itself."""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import pytest
import torch

from hybridnet_rl import metrics
from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import build_method
from hybridnet_rl.outcomes import SolverStatus
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.humans import human_cells
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from hybridnet_rl.solvers import cpsat_rounds
from hybridnet_rl.solvers.rounds_model import RoundsPlan


def practice_problem() -> ProblemSpec:
    """Round 1 is infeasible whatever the schedule, but a human who practises task 0 in it
    (listed before the violating task 1) makes round 2 feasible: only an infeasible round's
    executed prefix can get there."""
    inf = math.inf
    return ProblemSpec(
        durations=np.array([[30.0, 40.0], [10.0, 50.0]]),  # agent 0 robot, agent 1 human
        deadline=np.array([inf, 25.0]),
        waits=np.array([[1, 0, 0.0]]),
        is_human=np.array([False, True]),
        horizon=100.0,
        lc={
            "lc_c": np.array([[0.0, 5.0], [0.0, 50.0]]),
            "lc_k": np.array([[0.0, 35.0], [0.0, 0.0]]),
            "lc_beta": np.array([[0.0, 1.5], [0.0, 0.0]]),
        },
        name="practice",
    )


def tiny_problem(seed: int) -> ProblemSpec:
    gen = get_generator(
        "small", num_tasks=(3, 3), num_robots=1, num_humans=1, learning="gradual", seed=seed
    )
    return gen.sample(1)[0]


def all_schedules(n: int, m: int) -> torch.Tensor:
    """``[K, N, 2]`` every list: each order of the tasks times each agent per task."""
    rows = [
        [[t, agents[t]] for t in order]
        for order in itertools.permutations(range(n))
        for agents in itertools.product(range(m), repeat=n)
    ]
    return torch.tensor(rows, dtype=torch.int64)


def enumerate_totals(spec: ProblemSpec, rounds: int) -> torch.Tensor:
    """Sum of adjusted makespans of every sequence of ``rounds`` schedules, played in the
    environment (its evaluator, executed prefixes and learning)."""
    schedules = all_schedules(spec.num_tasks, spec.num_agents)
    k = schedules.shape[0]
    problems = problem_batch([spec])
    total = k**rounds
    env = MultiRoundSchedulingEnv(
        problems=problems[torch.zeros(total, dtype=torch.int64)],
        settings=RunSettings(rounds=rounds, seed=0),
    )
    td = env.reset()
    seq = torch.arange(total)
    value = torch.zeros(total, dtype=torch.float64)
    for r in range(rounds):
        choice = (seq // k ** (rounds - 1 - r)) % k
        td["action"] = schedules[choice]
        nxt = env.step(td)["next"]
        value += metrics.execution_value(nxt["makespan"], nxt["feasible"], td["horizon"])
        td = nxt.exclude("reward", "done", "terminated")
    return value


def play(spec: ProblemSpec, method: str, rounds: int, **options):
    settings = RunSettings(rounds=rounds, seed=0)
    solver = build_method(method, settings, time_limit=20.0, **options)
    result = run_method(solver, problem_batch([spec]), settings, progress=False)
    total = metrics.execution_value(result.makespan, result.feasible, result.horizon).sum()
    return solver, result, float(total)


CASES = [("practice", 2), ("practice", 3), (0, 2), (1, 2), (2, 2), (3, 3)]


@pytest.mark.parametrize(("which", "rounds"), CASES)
def test_joint_optimum_equals_enumeration(which, rounds):
    spec = practice_problem() if which == "practice" else tiny_problem(which)
    best = float(enumerate_totals(spec, rounds).min())
    solver, result, total = play(spec, "cpsat-rounds", rounds)
    (plan,) = solver.plan_log
    assert plan["optimal"]
    assert plan["objective"] == pytest.approx(best)
    assert plan["bound"] == pytest.approx(best)
    assert total == pytest.approx(best)  # playing the plan scores what it planned


def test_practice_in_an_infeasible_round_pays():
    spec = practice_problem()
    _, joint, total = play(spec, "cpsat-rounds", 2)
    _, _, myopic = play(spec, "cpsat", 2)
    assert joint.feasible[0].tolist() == [False, True]
    assert total == pytest.approx(100.0 + 22.0)  # horizon, then 12 + 10
    assert myopic == pytest.approx(200.0)  # the per-round optimum never gets there


def test_enumeration_finds_the_practice_problem_feasible_only_by_practising():
    totals = enumerate_totals(practice_problem(), 2)
    assert float(totals.min()) == pytest.approx(122.0)
    assert (totals >= 122.0).all() and (totals == 200.0).any()


def test_rolling_horizon_matches_the_joint_plan_when_deterministic():
    spec = tiny_problem(3)
    best = float(enumerate_totals(spec, 3).min())
    solver, _, total = play(spec, "cpsat-rolling", 3)
    assert total == pytest.approx(best)
    assert [p["rounds_planned"] for p in solver.plan_log] == [3, 2, 1]


def test_rolling_horizon_option_limits_each_plan():
    solver, _, _ = play(tiny_problem(0), "cpsat-rolling", 3, horizon=2)
    assert [p["rounds_planned"] for p in solver.plan_log] == [2, 2, 1]


def test_rolling_runs_on_stochastic_humans_and_noisy_estimates():
    gen = get_generator("small", learning="gradual", seed=1)
    problems = problem_batch(gen.sample(2))
    settings = RunSettings(rounds=2, stochastic=True, estimator_noise=True, seed=3)
    solver = build_method("cpsat-rolling", settings, time_limit=2.0)
    result = run_method(solver, problems, settings, progress=False)
    assert result.makespan.shape == (2, 2)
    assert [p["round"] for p in solver.plan_log] == [0, 0, 1, 1]
    assert torch.isfinite(result.runtime_s).all()


def test_plans_read_the_estimates_not_the_true_durations():
    settings = RunSettings(rounds=2, estimator_noise=True, seed=0)
    problems = problem_batch([tiny_problem(4)])
    td = MultiRoundSchedulingEnv(problems=problems, settings=settings).reset()
    hidden = td.clone()  # the true durations moved: the plan (an optimum) must not change
    hidden["durations"] = torch.where(human_cells(td), td["durations"] + 9, td["durations"])
    moved = td.clone()  # the estimates moved: it must
    moved["estimated_durations"] = torch.where(
        human_cells(td), td["estimated_durations"] + 30, td["estimated_durations"]
    )
    out = [build_method("cpsat-rounds", settings, time_limit=20.0)(x) for x in (td, hidden, moved)]
    assert all(int(o["plan_status"][0]) == SolverStatus.OPTIMAL for o in out)
    assert torch.equal(out[0]["plan_objective"], out[1]["plan_objective"])
    assert not torch.equal(out[0]["plan_objective"], out[2]["plan_objective"])


@pytest.mark.parametrize(
    ("settings", "options", "message"),
    [
        (RunSettings(semantics="reference"), {}, "exact semantics"),
        (RunSettings(), {"horizon": 0}, "horizon must be"),
        (RunSettings(), {"time_limit": 0.0}, "time_limit"),
    ],
)
def test_bad_options_are_refused(settings, options, message):
    from hybridnet_rl.solvers import get_solver

    with pytest.raises(ValueError, match=message):
        get_solver("cpsat-rounds", settings, **options)


def _no_plan(tables, *args, **kwargs):
    """A joint search that ends without any plan (not even the myopic hint's)."""
    rounds = tables.shape[0]
    return RoundsPlan(
        SolverStatus.UNKNOWN,
        [[] for _ in range(rounds)],
        np.zeros(rounds, bool),
        math.nan,
        math.nan,
        0.0,
    )


@pytest.mark.parametrize("method", ["cpsat-rounds", "cpsat-rolling"])
def test_no_plan_plays_edf_not_an_infeasible_stand_in(monkeypatch, method):
    gen = get_generator("small", learning="gradual", seed=0)
    problems = problem_batch(gen.sample(3))
    settings = RunSettings(rounds=3, seed=0)
    edf = run_method(build_method("edf", settings), problems, settings, progress=False)
    assert edf.feasible.any()  # the check below means something only where EDF is feasible
    monkeypatch.setattr(cpsat_rounds, "solve_rounds", _no_plan)
    solver = build_method(method, settings, time_limit=1.0)
    result = run_method(solver, problems, settings, progress=False)
    assert torch.equal(result.feasible, edf.feasible)
    assert torch.allclose(result.makespan, edf.makespan, equal_nan=True)
    assert all(p["fallback"] and p["played"] == "edf" for p in solver.plan_log)


def test_a_failed_joint_search_plays_the_myopic_plan(monkeypatch):
    spec = tiny_problem(3)
    stopped = functools.partial(cpsat_rounds.solve_rounds, deterministic_limit=1e-9)
    monkeypatch.setattr(cpsat_rounds, "solve_rounds", stopped)
    solver, result, total = play(spec, "cpsat-rounds", 3)
    (plan,) = solver.plan_log
    assert plan["fallback"] and plan["played"] == "myopic-cpsat"
    assert result.feasible.all()
    assert total <= plan["objective"] + 1e-9  # it plays the myopic plan it reports
