"""The batched evaluator against worked examples, an independent STN oracle and properties."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridnet_rl.problem.schedule import FAILURES, ScheduleError, evaluate_schedule
from hybridnet_rl.problem.spec import ProblemSpec, problem_batch
from tests.conftest import random_spec
from tests.stn_oracle import check


def as_action(pairs_list, n):
    rows = [list(p) + [(-1, -1)] * (n - len(p)) for p in pairs_list]
    return torch.tensor(rows, dtype=torch.int64)


def random_pairs(spec, rng):
    order = rng.permutation(spec.num_tasks)
    return [(int(t), int(rng.integers(spec.num_agents))) for t in order]


def example_b() -> ProblemSpec:
    """docs/reference-semantics.md §1.5: test_training_set problem_0005 (executed durations)."""
    file_dur = np.array(
        [
            [44, 64, 91, 76],
            [21, 92, 59, 91],
            [80, 75, 73, 74],
            [28, 43, 44, 24],
            [30, 37, 45, 16],
            [73, 31, 57, 57],
            [25, 71, 95, 30],
            [21, 28, 71, 80],
            [100, 83, 67, 86],
        ],
        dtype=float,
    )
    durations = file_dur.copy()
    durations[:, 2] = [59, 36, 42, 45, 43, 98, 50, 65, 87]
    durations[:, 3] = [83, 49, 86, 38, 93, 60, 67, 32, 51]
    deadline = np.full(9, np.inf)
    deadline[[1, 5]] = [43, 44]
    waits = np.array([[2, 5, 6], [4, 3, 9], [7, 4, 6]], dtype=float)  # 0-based (i, j, w)
    return ProblemSpec(durations, deadline, waits, np.array([0, 0, 1, 1], bool), file_dur)


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_example_a(small_specs, semantics):
    plan = {0: [5, 7, 8], 1: [6, 10], 2: [4, 9], 3: [1, 2, 3]}
    agent_of = {t: a for a, ts in plan.items() for t in ts}
    pairs = [(t - 1, agent_of[t]) for t in [4, 6, 1, 5, 2, 7, 9, 10, 3, 8]]
    res = evaluate_schedule(problem_batch(small_specs[:1]), as_action([pairs], 10), semantics)
    assert res["feasible"].item() and res["makespan"].item() == 187
    assert res["start_time"][0, 9].item() == 53 and res["finish_time"][0, 8].item() == 187


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_example_b(semantics):
    spec = example_b()
    assert spec.horizon == 602
    plan = {0: [2, 7, 5, 8], 1: [6, 1], 2: [3], 3: [4, 9]}
    agent_of = {t: a for a, ts in plan.items() for t in ts}
    pairs = [(t - 1, agent_of[t]) for t in [2, 4, 6, 7, 9, 1, 3, 5, 8]]
    res = evaluate_schedule(problem_batch([spec]), as_action([pairs], 9), semantics)
    assert res["feasible"].item() and res["makespan"].item() == 104
    expected_start = {2: 0, 7: 21, 5: 47, 8: 83, 6: 0, 1: 31, 3: 37, 4: 0, 9: 38}
    for task, start in expected_start.items():
        assert res["start_time"][0, task - 1].item() == start


def agreement(specs, semantics, count, seed, restrict_same_time=False):
    rng = np.random.default_rng(seed)
    chosen = [specs[i] for i in rng.integers(len(specs), size=count)]
    pairs = [random_pairs(s, rng) for s in chosen]
    td = problem_batch(chosen)
    res = evaluate_schedule(
        td,
        as_action(pairs, td["task_mask"].shape[1]),
        semantics,
        restrict_same_time=restrict_same_time,
    )
    feasible_seen = 0
    for idx, (spec, p) in enumerate(zip(chosen, pairs, strict=True)):
        ok, makespan, executed = check(spec, p, semantics, restrict_same_time)
        assert bool(res["feasible"][idx]) == ok, (spec.name, p)
        if semantics == "reference" or ok:
            assert res["makespan"][idx].item() == pytest.approx(makespan), (spec.name, p)
            assert res["num_executed"][idx].item() == executed, (spec.name, p)
        feasible_seen += ok
    return feasible_seen


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_agrees_with_stn_oracle(small_specs, medium_specs, semantics):
    """>= 1000 random schedules per semantics over the shared small and medium sets."""
    feasible_small = agreement(small_specs, semantics, 600, seed=1)
    feasible_medium = agreement(medium_specs, semantics, 400, seed=2)
    # Both outcomes must be exercised, otherwise agreement says little.
    assert 0 < feasible_small < 600 and 0 < feasible_medium + feasible_small < 1000


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_restrict_same_time_agrees(small_specs, semantics):
    agreement(small_specs, semantics, 150, seed=3, restrict_same_time=True)


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_random_problems_with_cycles_agree(semantics):
    rng = np.random.default_rng(4)
    specs = [random_spec(rng, int(rng.integers(3, 9)), int(rng.integers(1, 4))) for _ in range(40)]
    agreement(specs, semantics, 300, seed=5)


problems = st.builds(
    lambda seed, n, m: random_spec(np.random.default_rng(seed), n, m),
    st.integers(0, 10**6),
    st.integers(1, 8),
    st.integers(1, 4),
)


@settings(max_examples=60, deadline=None)
@given(problems, st.integers(0, 10**6))
def test_feasible_results_satisfy_every_constraint(spec, seed):
    pairs = random_pairs(spec, np.random.default_rng(seed))
    res = evaluate_schedule(problem_batch([spec]), as_action([pairs], spec.num_tasks))
    if not res["feasible"].item():
        assert FAILURES[res["failure"].item()] != "none"
        return
    s, f = res["start_time"][0].double().numpy(), res["finish_time"][0].double().numpy()
    assert (s >= 0).all()
    for task, agent in pairs:
        assert f[task] == pytest.approx(s[task] + spec.durations[task, agent])
    last = {}
    for task, agent in pairs:
        if agent in last:
            assert s[task] >= f[last[agent]]
        last[agent] = task
    for i, j, w in spec.waits:
        assert s[int(i)] >= f[int(j)] + w
    assert (f <= spec.deadline).all() and (f <= spec.horizon).all()
    assert res["makespan"].item() == pytest.approx(f.max())


@settings(max_examples=60, deadline=None)
@given(problems, st.integers(0, 10**6))
def test_reordering_other_agents_changes_nothing(spec, seed):
    rng = np.random.default_rng(seed)
    pairs = random_pairs(spec, rng)
    # A random interleaving that keeps each agent's own order.
    queues = {a: [p for p in pairs if p[1] == a] for a in range(spec.num_agents)}
    agents = [p[1] for p in pairs]
    rng.shuffle(agents)
    shuffled = [queues[a].pop(0) for a in agents]
    td = problem_batch([spec, spec])
    res = evaluate_schedule(td, as_action([pairs, shuffled], spec.num_tasks))
    assert res["feasible"][0] == res["feasible"][1]
    torch.testing.assert_close(res["start_time"][0], res["start_time"][1], equal_nan=True)
    assert res["makespan"][0] == res["makespan"][1] or not res["feasible"][0]


@settings(max_examples=40, deadline=None)
@given(problems, st.integers(0, 10**6), st.sampled_from(["repeat", "missing", "agent", "task"]))
def test_malformed_schedules_raise(spec, seed, kind):
    rng = np.random.default_rng(seed)
    pairs = random_pairs(spec, rng)
    if kind == "repeat" and len(pairs) > 1:
        pairs[-1] = (pairs[0][0], pairs[-1][1])
    elif kind == "missing" or (kind == "repeat"):
        pairs = pairs[:-1]
    elif kind == "agent":
        pairs[0] = (pairs[0][0], spec.num_agents + int(rng.integers(0, 3)))
    else:
        pairs[0] = (spec.num_tasks + 1, pairs[0][1])
    with pytest.raises(ScheduleError, match="problem 0"):
        evaluate_schedule(problem_batch([spec]), as_action([pairs], spec.num_tasks))


def test_padded_batch_matches_single_problems(small_specs, medium_specs):
    rng = np.random.default_rng(6)
    specs = small_specs[:5] + medium_specs[:5]
    pairs = [random_pairs(s, rng) for s in specs]
    batch = problem_batch(specs)
    res = evaluate_schedule(batch, as_action(pairs, batch["task_mask"].shape[1]), "reference")
    for idx, (spec, p) in enumerate(zip(specs, pairs, strict=True)):
        single = evaluate_schedule(
            problem_batch([spec]), as_action([p], spec.num_tasks), "reference"
        )
        assert single["makespan"].item() == res["makespan"][idx].item()
        assert single["feasible"].item() == res["feasible"][idx].item()


def test_unknown_semantics_is_rejected(small_specs):
    td = problem_batch(small_specs[:1])
    with pytest.raises(ValueError, match="semantics"):
        evaluate_schedule(
            td, as_action([random_pairs(small_specs[0], np.random.default_rng())], 10), "x"
        )


@pytest.mark.parametrize("semantics", ["exact", "reference"])
def test_agrees_with_oracle_on_good_schedules(medium_specs, semantics):
    """EDF schedules are mostly feasible on medium, where random ones almost never are."""
    from hybridnet_rl.solvers import get_solver

    specs = medium_specs[:100]
    td = problem_batch(specs)
    action = get_solver("edf")(td.clone())["action"]
    res = evaluate_schedule(td, action, semantics)
    for idx, spec in enumerate(specs):
        pairs = [tuple(row) for row in action[idx].tolist() if row[0] >= 0]
        ok, makespan, executed = check(spec, pairs, semantics)
        assert bool(res["feasible"][idx]) == ok, spec.name
        if ok:
            assert res["makespan"][idx].item() == pytest.approx(makespan)
    assert res["feasible"].sum() > 50
