"""CP-SAT under the reference prefix rule: the order search and its statuses."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.outcomes import found_schedule
from hybridnet_rl.problem.schedule import evaluate_schedule, file_minimum
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from hybridnet_rl.solvers import SolverStatus, get_solver, solve_cpsat
from hybridnet_rl.solvers.reference_order import reference_order
from tests.conftest import random_spec

# Seeds of random problems (see ``drawn``) whose CP-SAT start-time order fails the prefix rule:
# an order passing it exists for the first two; none of the third's orders passes.
REORDERED, NO_ORDER = (869, 1102), 800

REFERENCE = RunSettings(semantics="reference")


def drawn(seed: int) -> ProblemSpec:
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(6, 11)), int(rng.integers(2, 5))
    return random_spec(rng, n, m)


def merges(chains: list[list]) -> list[list]:
    """Every interleaving of the chains that keeps each chain's order."""
    if not any(chains):
        return [[]]
    out = []
    for c, chain in enumerate(chains):
        if chain:
            rest = [*chains[:c], chain[1:], *chains[c + 1 :]]
            out += [[chain[0], *tail] for tail in merges(rest)]
    return out


def passing_merges(td, action) -> int:
    """How many orders of the schedule's agent sequences pass the prefix rule (brute force)."""
    pairs = [p for p in action[0].tolist() if p[0] >= 0]
    chains = [[p for p in pairs if p[1] == a] for a in sorted({p[1] for p in pairs})]
    rows = [order + [[-1, -1]] * (action.shape[1] - len(pairs)) for order in merges(chains)]
    k = len(rows)
    res = evaluate_schedule(td.expand(k), torch.tensor(rows), "reference", validate=False)
    return int(res["feasible"].sum())


@pytest.fixture(scope="module")
def hard():
    """The three problems and CP-SAT's exact-semantics result on them."""
    td = problem_batch([drawn(s) for s in (*REORDERED, NO_ORDER)])
    return td, get_solver("cpsat", RunSettings())(td.clone())


def test_start_time_order_fails_on_these(hard):
    td, exact = hard
    assert (exact["solver_status"] == SolverStatus.OPTIMAL).all()
    assert evaluate_schedule(td, exact["action"])["feasible"].all()
    assert not evaluate_schedule(td, exact["action"], "reference")["feasible"].any()


@pytest.mark.parametrize("idx", range(3))
def test_search_finds_an_order_exactly_when_one_exists(hard, idx):
    td, exact = hard
    one, action = td[idx : idx + 1], exact["action"][idx : idx + 1]
    ordered, passes, capped = reference_order(one, action, one["durations"])
    assert bool(passes[0]) == (passing_merges(one, action) > 0) == (idx < len(REORDERED))
    assert not capped[0]
    if passes[0]:  # same agent sequences: same times and makespan as the exact schedule
        ref = evaluate_schedule(one, ordered, "reference")
        ex = evaluate_schedule(one, action)
        assert ref["feasible"][0] and ref["makespan"][0] == ex["makespan"][0]
        for a in range(one["agent_mask"].shape[1]):
            assert [t for t, b in ordered[0].tolist() if b == a] == [
                t for t, b in action[0].tolist() if b == a
            ]


def test_reference_solver_statuses(hard):
    td, exact = hard
    out = get_solver("cpsat", REFERENCE)(td.clone())
    assert out["solver_status"].tolist() == [1, 1, int(SolverStatus.NO_ORDER)]
    ref = evaluate_schedule(td, out["action"], "reference")
    assert ref["feasible"].tolist() == [True, True, False]
    ex = evaluate_schedule(td, exact["action"])
    torch.testing.assert_close(ref["makespan"][:2], ex["makespan"][:2])


def test_search_cap_is_reported(hard):
    td, _ = hard
    settings = RunSettings(rounds=1, semantics="reference")
    solver = get_solver("cpsat", settings, max_order_states=1, order_retries=0)
    out = solver(td[:1].clone())
    assert out["solver_status"].tolist() == [int(SolverStatus.ORDER_CAP)]
    result = run_method(solver, td[:1], settings, progress=False)
    assert result.records(["a"])[0]["status"] == "unknown" and not result.feasible.any()
    assert "order passing the reference prefix rule capped" in result.gave_up_note()
    with pytest.raises(ValueError, match="max_order_states"):
        get_solver("cpsat", max_order_states=0)
    with pytest.raises(ValueError, match="order_retries"):
        get_solver("cpsat", order_retries=-1)


def test_orders_that_pass_are_kept(small_specs):
    td = problem_batch(small_specs[:8])
    exact = get_solver("cpsat")(td.clone())
    ref = get_solver("cpsat", REFERENCE)(td.clone())
    assert torch.equal(exact["action"], ref["action"])
    assert torch.equal(exact["solver_status"], ref["solver_status"])


def tiny(seed: int) -> ProblemSpec:
    """5-6 tasks, 2 agents, many deadlines and waits: small enough to try every list order."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 7))
    durations = rng.integers(5, 30, size=(n, 2)).astype(float)
    file_durations = np.clip(durations + rng.integers(-12, 12, size=(n, 2)), 1, None)
    deadline = np.where(rng.random(n) < 0.5, rng.integers(15, 80, size=n), np.inf)
    pairs = [(i, j) for i in range(n) for j in range(i) if rng.random() < 0.35]
    waits = [(i, j, float(rng.integers(0, 6))) for i, j in pairs]
    return ProblemSpec(
        durations=durations,
        deadline=deadline.astype(float),
        waits=np.array(waits).reshape(-1, 3),
        is_human=np.array([False, True]),
        file_durations=file_durations,
    )


# Of tiny(0..299), 163 have an exact schedule; the 2 below have none passing the prefix rule.
@pytest.mark.parametrize("seed", [2, 3, 5, 6, 158, 203])
def test_prefix_rule_model_is_a_relaxation(seed):
    """CP-SAT with the prefix rule's conditions is infeasible exactly where no list order of any
    schedule passes the rule, and elsewhere its bound never exceeds the best that passes."""
    spec = tiny(seed)
    td = problem_batch([spec])
    n, m = spec.num_tasks, spec.num_agents
    rows = torch.tensor(
        [
            list(zip(order, agents, strict=True))
            for order in itertools.permutations(range(n))
            for agents in itertools.product(range(m), repeat=n)
        ]
    )
    ref = evaluate_schedule(td.expand(len(rows)), rows, "reference", validate=False)
    waits = [(int(i), int(j), w) for i, j, w in spec.waits]
    args = (spec.durations, spec.deadline, waits, spec.horizon)
    assert solve_cpsat(*args).status == SolverStatus.OPTIMAL
    res = solve_cpsat(*args, prefix_minimum=file_minimum(td)[0].numpy())
    if not ref["feasible"].any():
        assert res.status == SolverStatus.INFEASIBLE
        out = get_solver("cpsat", REFERENCE)(td.clone())
        assert out["solver_status"].tolist() == [int(SolverStatus.INFEASIBLE)]
        return
    assert res.status == SolverStatus.OPTIMAL
    assert res.bound <= ref["makespan"][ref["feasible"]].min()


def paper_or_large(name: str):
    if name.startswith("large:"):  # problems of the paper tables' generated large set
        from hybridnet_rl.problem.generator import get_generator

        specs = get_generator("large", seed=0).sample(200)
        return problem_batch([specs[int(i)] for i in name.split(":")[1].split(",")])
    from hybridnet_rl.problem.io import load_data

    return problem_batch(load_data(f"paper:{name}"))


# Of the generated large set (seed 0) only problems 50, 144 and 196 (0-based) fail in start-time
# order (the whole set costs ~20 min per semantics here, so the test takes those three). For 144
# CP-SAT's schedule passes as listed; for 50 and 196 no order of any schedule passes the prefix
# rule: CP-SAT with the rule's necessary conditions added is infeasible (statuses INFEASIBLE),
# although both have exact schedules. So 137 of the 139 exact-feasible problems are
# reference-feasible, and that is the most any method can reach there.
PROVEN_INFEASIBLE = {"small": [], "medium": [], "large:50,144,196": [0, 2]}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PROVEN_INFEASIBLE))
def test_reference_feasibility_equals_exact(name):
    """Under reference semantics CP-SAT is feasible exactly where it is under exact semantics,
    except where it proves that no schedule passes the prefix rule."""
    td = paper_or_large(name)
    exact = get_solver("cpsat", time_limit=20.0)(td.clone())
    ref = get_solver("cpsat", REFERENCE, time_limit=20.0)(td.clone())
    ex_ok = evaluate_schedule(td, exact["action"])["feasible"] & found_schedule(
        exact["solver_status"]
    )
    ref_ok = evaluate_schedule(td, ref["action"], "reference")["feasible"]
    assert torch.equal(ref_ok, ref_ok & found_schedule(ref["solver_status"]))
    # exact-feasible problems that CP-SAT proves no schedule of passes the prefix rule
    proven = (ref["solver_status"] == SolverStatus.INFEASIBLE) & ex_ok
    assert proven.nonzero().flatten().tolist() == PROVEN_INFEASIBLE[name]
    missed = (ex_ok & ~proven & ~ref_ok).nonzero()
    assert torch.equal(ref_ok, ex_ok & ~proven), f"fails the prefix rule: {missed}"
