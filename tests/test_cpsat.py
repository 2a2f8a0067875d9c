"""The CP-SAT exact solver: optimality on brute-forceable problems, proofs, the shared sets."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from hybridnet_rl import metrics, outcomes
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.metrics import adjusted_makespan
from hybridnet_rl.outcomes import classify
from hybridnet_rl.paper.published import KNOWN_OPTIMUM
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.schedule import ScheduleError, evaluate_schedule, validate_action
from hybridnet_rl.problem.spec import ProblemError, ProblemSpec, problem_batch
from hybridnet_rl.solvers import SolverStatus, get_solver, solve_cpsat
from tests.conftest import random_spec

ONE_ROUND = RunSettings(rounds=1)


def brute_force_optimum(spec: ProblemSpec) -> float:
    """Smallest feasible makespan over every (order, assignment), ``inf`` if none is feasible."""
    n, m = spec.num_tasks, spec.num_agents
    rows = [
        list(zip(order, agents, strict=True))
        for order in itertools.permutations(range(n))
        for agents in itertools.product(range(m), repeat=n)
    ]
    td = problem_batch([spec] * len(rows))
    res = evaluate_schedule(td, torch.tensor(rows))
    return res["makespan"][res["feasible"]].min().item() if res["feasible"].any() else np.inf


@pytest.mark.parametrize("acyclic", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_optimum_matches_brute_force(seed, acyclic):
    spec = random_spec(np.random.default_rng(seed), 4, 2)
    if acyclic:  # keep waits i -> j with i > j only, so most of these problems are solvable
        spec.waits = spec.waits[spec.waits[:, 0] > spec.waits[:, 1]]
    best = brute_force_optimum(spec)
    td = get_solver("cpsat")(problem_batch([spec]))
    status = SolverStatus(int(td["solver_status"][0]))
    if np.isinf(best):
        assert status == SolverStatus.INFEASIBLE
        return
    assert status == SolverStatus.OPTIMAL
    assert td["solver_bound"][0].item() == best
    res = evaluate_schedule(td, td["action"])
    assert res["feasible"][0] and res["makespan"][0].item() == best


def test_hand_made_optimum():
    # Tasks 0 and 1 are fast only on agent 0; task 2 must wait 4 after task 0. Optimum: agent 0
    # runs 0 then 1 (finish 8); task 2 on agent 1 starts at 3 + 4 = 7 and ends at 13.
    spec = ProblemSpec(
        durations=np.array([[3.0, 20.0], [5.0, 20.0], [9.0, 6.0]]),
        waits=np.array([[2, 0, 4.0]]),
    )
    res = solve_cpsat(spec.durations, spec.deadline, [(2, 0, 4.0)], spec.horizon)
    assert res.status == SolverStatus.OPTIMAL and res.objective == 13.0 == res.bound
    assert res.finish[2] == 13.0 and {(0, 0), (1, 0), (2, 1)} == set(res.pairs)
    td = get_solver("cpsat")(problem_batch([spec]))
    # listed by earliest start, which CP-SAT's own times (task 1 may start anywhere in 3..8) miss
    assert td["action"][0].tolist() == [[0, 0], [1, 0], [2, 1]]
    assert evaluate_schedule(td, td["action"])["finish_time"][0].tolist() == [3.0, 8.0, 13.0]


def test_optional_intervals_of_one_task_end_apart():
    # With one end variable shared by a task's optional intervals (sizes differing per agent),
    # CP-SAT 9.15 called 46 optimal here (seed 0) although the schedule below makes 44.
    dur = np.array(
        [[22.0, 6.0], [9.0, 13.0], [22.0, 14.0], [10.0, 15.0], [28.0, 15.0], [21.0, 10.0]]
    )
    deadline = np.array([np.inf, np.inf, 55.0, 48.0, 54.0, np.inf])
    waits = [(1, 0, 2.0), (2, 1, 0.0), (4, 1, 1.0), (5, 0, 1.0), (5, 1, 0.0), (5, 3, 5.0)]
    spec = ProblemSpec(durations=dur, deadline=deadline, waits=np.array(waits))
    known = torch.tensor([[[0, 1], [3, 0], [1, 0], [5, 1], [2, 0], [4, 1]]])
    res = evaluate_schedule(problem_batch([spec]), known)
    assert res["feasible"][0] and res["makespan"][0] == 44.0
    for seed in range(3):
        out = solve_cpsat(dur, deadline, waits, spec.horizon, seed=seed)
        assert out.status == SolverStatus.OPTIMAL and out.objective == 44.0 == out.bound


@pytest.mark.parametrize(
    "durations, deadline, waits",
    [
        ([[10.0, 12.0]], [9.0], []),  # too slow on every agent
        ([[5.0, 5.0], [5.0, 5.0]], [np.inf, 12.0], [(1, 0, 3.0)]),  # wait chain 5 + 3 + 5 > 12
        ([[4.0, 30.0], [4.0, 30.0]], [6.0, 6.0], []),  # both need agent 0 by t = 6
    ],
)
def test_proves_infeasible_and_emits_a_stand_in(durations, deadline, waits):
    spec = ProblemSpec(
        durations=np.array(durations), deadline=np.array(deadline), waits=np.array(waits)
    )
    td = problem_batch([spec])
    out = get_solver("cpsat")(td.clone())
    assert out["solver_status"][0] == SolverStatus.INFEASIBLE
    assert torch.isnan(out["solver_bound"][0])
    validate_action(td, out["action"])
    assert not evaluate_schedule(td, out["action"])["feasible"][0]


def test_time_scale_handles_fractional_times():
    spec = ProblemSpec(durations=np.array([[2.5, 4.0], [2.5, 4.0], [2.5, 4.0]]))
    exact = solve_cpsat(spec.durations, spec.deadline, [], spec.horizon, time_scale=2.0)
    assert exact.status == SolverStatus.OPTIMAL and exact.objective == 5.0  # 2 x 2.5 vs 4


def test_options_are_checked():
    with pytest.raises(ValueError, match="positive"):
        get_solver("cpsat", time_limit=0)
    with pytest.raises(ValueError, match="num_workers"):
        get_solver("cpsat", num_workers=0)


def test_shared_problems_optimal_or_proven_infeasible():
    specs = load_data("paper:small", limit=12) + load_data("paper:medium", limit=2)
    td = problem_batch(specs)
    out = get_solver("cpsat", time_limit=10.0)(td.clone())
    status = out["solver_status"]
    assert ((status == SolverStatus.OPTIMAL) | (status == SolverStatus.INFEASIBLE)).all()
    assert status[1] == SolverStatus.INFEASIBLE  # small problem 2, docs/reference-semantics.md §1.6
    opt = status == SolverStatus.OPTIMAL
    for semantics in ("exact", "reference"):
        res = evaluate_schedule(td, out["action"], semantics)
        assert torch.equal(res["feasible"], opt)
        torch.testing.assert_close(res["makespan"][opt], out["solver_bound"][opt])
    assert (out["solve_time"] > 0).all()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(KNOWN_OPTIMUM))
def test_reproduces_shared_set_ceilings(name):
    ceiling, adjusted = KNOWN_OPTIMUM[name]
    td = problem_batch(load_data(f"paper:{name}"))
    optimal = round(ceiling * td.batch_size[0] / 100)
    infeasible = td.batch_size[0] - optimal
    out = get_solver("cpsat", time_limit=20.0)(td.clone())
    status = out["solver_status"]
    assert (status == SolverStatus.OPTIMAL).sum() == optimal
    assert (status == SolverStatus.INFEASIBLE).sum() == infeasible
    res = evaluate_schedule(td, out["action"])
    assert torch.equal(res["feasible"], status == SolverStatus.OPTIMAL)
    assert adjusted_makespan(res["makespan"], res["feasible"], td["horizon"]) == pytest.approx(
        adjusted, abs=0.005
    )
    ref = evaluate_schedule(td, out["action"], "reference")
    assert torch.equal(ref["feasible"], res["feasible"])  # the emitted order passes the prefix rule


# Four tasks on two identical agents: optimum 10 (5 + 4 | 7 + 3).
TWIN = ProblemSpec(durations=np.array([[5.0, 5.0], [7.0, 7.0], [3.0, 3.0], [4.0, 4.0]]))


@pytest.mark.parametrize(
    "hint, makespan",
    [([[1, 1], [0, 0], [2, 0], [3, 1]], 11.0), ([[0, 0], [1, 0], [2, 0], [3, 0]], 19.0)],
)
@pytest.mark.parametrize("padded", [False, True])
def test_hint_is_the_first_incumbent(hint, makespan, padded):
    specs, hints = [TWIN], [hint]
    if padded:  # a longer problem beside it gives TWIN's hint a padding row
        specs.append(ProblemSpec(durations=np.full((5, 2), 2.0)))
        hints = [hint + [[-1, -1]], [[k, k % 2] for k in range(5)]]
    td = problem_batch(specs)
    out = get_solver("cpsat")(td.clone(), hint=torch.tensor(hints))
    log = out["solver_incumbents"][0]
    log = log[~torch.isnan(log[:, 0])]
    assert log[0, 1].item() == makespan  # CP-SAT started from the hinted schedule
    assert log[-1, 1].item() == 10.0 == out["solver_bound"][0].item()
    assert (log[1:, 1] < log[:-1, 1]).all() and (log[1:, 0] >= log[:-1, 0]).all()
    assert (log[:, 0] <= out["solve_time"][0].item() + 1e-6).all()
    assert (log[:, 2] <= log[:, 1]).all()
    plain = get_solver("cpsat")(td[:1].clone())["solver_incumbents"][0]
    assert plain[0, 1].item() != 19.0


@pytest.mark.parametrize("hint_edf", [False, True])
@pytest.mark.parametrize("scale, count", [("small", 8), ("medium", 4)])
def test_cpsat_edf_starts_from_edf(scale, count, hint_edf):
    td = get_generator(scale, seed=3)(count)
    edf = get_solver("edf")(td.clone())
    # a wall-clock budget far above the ~1-3 s these proofs take idle, so a loaded machine
    # still finishes them (the test is about the hint and the proof, not the speed)
    hinted = get_solver("cpsat-edf", time_limit=30.0, hint_edf=hint_edf)(td.clone())
    log = hinted["solver_incumbents"]
    edf_res = evaluate_schedule(td, edf["action"])
    ok = edf_res["feasible"]
    assert ok.any()
    # EDF's feasible schedule is the first incumbent; the log only improves after it
    assert torch.equal(log[ok, 0, 1].float(), edf_res["makespan"][ok])
    span = torch.where(torch.isnan(log[..., 1]), math.inf, log[..., 1])
    kept = torch.isfinite(span)
    assert (span[kept] <= span.cummin(-1).values[kept]).all()
    res = evaluate_schedule(td, hinted["action"])
    assert res["feasible"][ok].all() and (res["makespan"][ok] <= edf_res["makespan"][ok]).all()
    status = hinted["solver_status"]
    assert (status[ok] == SolverStatus.OPTIMAL).all()
    assert torch.equal(res["makespan"][ok], hinted["solver_bound"][ok])
    assert (hinted["solve_time"] >= torch.nan_to_num(log[..., 0], nan=0).amax(-1)).all()


def test_neighbourhood_search_improves_a_hint():
    td = problem_batch([TWIN])
    solver = get_solver("cpsat", lns_only=True, time_limit=5.0)
    with pytest.raises(ValueError, match="hint"):
        solver(td.clone())
    out = solver(td.clone(), hint=torch.tensor([[[0, 0], [1, 0], [2, 0], [3, 0]]]))
    log = out["solver_incumbents"][0]
    assert log[0, 1].item() == 19.0  # it starts from the hint, all on one agent
    assert evaluate_schedule(td, out["action"])["makespan"].item() == 10.0


def test_malformed_hint_is_rejected():
    td = problem_batch([TWIN])
    with pytest.raises(ScheduleError):
        get_solver("cpsat")(td, hint=torch.tensor([[[0, 0], [0, 1], [2, 0], [3, 0]]]))


@pytest.mark.parametrize(
    "overrides, what",
    [
        ({"durations": np.array([[1e20, 3.0], [2.0, 2.0]])}, "durations"),
        ({"durations": np.ones((2, 2)), "waits": np.array([[1, 0, 1e19]])}, "waits"),
    ],
)
def test_too_large_times_raise_a_problem_error(overrides, what):
    # ProblemSpec (and so the loader) refuses times beyond 2**24 already; a batch edited by hand
    # can still hold them, and CP-SAT then refuses them in one line too.
    with pytest.raises(ProblemError, match="16777216"):
        ProblemSpec(**overrides)
    td = problem_batch([TWIN, TWIN])
    if what == "durations":
        for key in ("durations", "estimated_durations"):
            td[key][1, 0, 0] = 1e20
    else:
        td["wait"][1, 1, 0], td["wait_mask"][1, 1, 0] = 1e19, True
    with pytest.raises(ProblemError, match=f"problem 1: {what} too large for CP-SAT"):
        get_solver("cpsat")(td)


def test_no_schedule_is_never_another_methods(small_specs):
    """Out of time: status unknown, no makespan or schedule, counted infeasible."""
    td = problem_batch(small_specs[:3])
    result = run_method(
        get_solver("cpsat", ONE_ROUND, time_limit=1e-6), td, ONE_ROUND, progress=False, name="cpsat"
    )
    assert (result.solver_status == SolverStatus.UNKNOWN).all()
    assert not result.feasible.any() and torch.isnan(result.makespan).all()
    summary = result.summary()
    assert (summary["unknown"], summary["optimal"], summary["feasible_unproven"]) == (3, 0, 0)
    assert "cpsat gave up on 3 of 3 (3 no schedule within the time limit)" == result.gave_up_note()
    rec = result.records(["a", "b", "c"])
    assert [(r["status"], r["makespan"], r["schedule"]) for r in rec] == [("unknown", None, [])] * 3
    assert summary["adjusted_makespan"] == pytest.approx(td["horizon"].double().mean().item())


def test_records_and_summary_carry_optimality_and_bound(small_specs):
    td = problem_batch(small_specs[:4])  # problem 2 is infeasible (reference §1.5)
    cpsat = run_method(get_solver("cpsat", ONE_ROUND), td, ONE_ROUND, progress=False)
    edf = run_method(get_solver("edf", ONE_ROUND), td, ONE_ROUND, progress=False)
    rec = cpsat.records(list("abcd"))
    assert [r["optimal"] for r in rec] == [True, False, True, True]
    assert rec[1]["bound"] is None and rec[1]["status"] == "infeasible"
    assert all(r["bound"] == r["makespan"] for i, r in enumerate(rec) if i != 1)
    s = cpsat.summary()
    assert (s["optimal"], s["feasible_unproven"], s["infeasible"], s["unknown"]) == (3, 0, 1, 0)
    assert s["gap_to_bound_pct"] == 0.0 and cpsat.gave_up_note() == ""
    assert all(r["bound"] is None and not r["optimal"] for r in edf.records(list("abcd")))
    e = edf.summary()
    assert "gap_to_bound_pct" not in e and e["optimal"] == 0
    assert e["feasible_unproven"] + e["infeasible"] == 4 and e["unknown"] == 0


def test_gap_to_bound_and_outcome_counts():
    makespan = torch.tensor([110.0, 100.0, 50.0, 70.0])
    feasible = torch.tensor([True, True, False, False])
    horizon = torch.tensor([300.0])
    bound = torch.tensor([100.0, 100.0, 200.0, float("nan")])
    # (110 - 100) / 100, 0, (300 - 200) / 200: the infeasible one counts with the horizon
    assert metrics.gap_to_bound_pct(makespan, feasible, horizon, bound) == pytest.approx(20.0)
    status = torch.tensor([SolverStatus.FEASIBLE, SolverStatus.OPTIMAL, SolverStatus.OPTIMAL, 4])
    counts = outcomes.count(classify(feasible, status))
    assert counts == {
        "optimal": 1,
        "feasible_unproven": 1,
        "infeasible": 1,
        "stalled": 0,
        "unknown": 1,
    }


def test_deterministic_limit_stops_the_same_way_every_run():
    """A search stopped by deterministic time (one worker) ends the same on every run."""
    td = get_generator("large", seed=1, num_tasks=(40, 40), num_robots=4, num_humans=4)(1)
    runs = [
        get_solver("cpsat", time_limit=60.0, deterministic_limit=0.02)(td.clone()) for _ in range(2)
    ]
    assert int(runs[0]["solver_status"][0]) == SolverStatus.FEASIBLE  # the limit did stop it
    assert torch.equal(runs[0]["action"], runs[1]["action"])
    assert torch.equal(runs[0]["solver_bound"], runs[1]["solver_bound"])


def test_probing_off_still_proves_the_optimum():
    td = problem_batch([TWIN])
    out = get_solver("cpsat", probing_level=0)(td)
    assert out["solver_status"][0] == SolverStatus.OPTIMAL and out["solver_bound"][0] == 10.0
