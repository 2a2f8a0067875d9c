"""Learning-aware CP-SAT over several rounds: the joint model and the ``cpsat-rounds`` solver.

One CP-SAT model covers ``R`` rounds of a problem. In round ``r`` a human's duration of task
``j`` is a table lookup (element constraint) over the number of times that human executed ``j``
in the model's earlier rounds, the table holding the learning curve truncated as the environment
truncates it. The objective is the sum of the rounds' *adjusted makespans*
(:func:`~hybridnet_rl.metrics.execution_value`: the makespan of a feasible round, the horizon of
an infeasible one), the total every learning benchmark reports.

An infeasible round is modelled, not excluded: under the exact semantics it still executes the
list rows before the first violating one, and that practice counts in later rounds. The model
picks, per round, a set ``E`` of executed tasks that meet their deadline and the horizon, and
that come first on every agent (a cut time per agent: tasks of ``E`` end by it, the others
start after it). Listing ``E`` first (by start time) then the rest gives a schedule whose
executed prefix contains ``E``. A round is feasible exactly when ``E`` holds every task. Practice
never makes a duration longer, and the earliest-start times are monotone in the durations, so
executing more than ``E`` never hurts a later round: the model's optimum is the optimum over
every sequence of schedules, and playing its plan scores at most its objective (deterministic
durations, exact semantics, no ``restrict_same_time`` rule). What the model does not cover:
the training reward's infeasible term (prefix makespan plus ``C_i`` times the remaining work,
:mod:`hybridnet_rl.envs.reward`), the reference semantics (where humans never learn), and
non-integer data (it needs integer durations, deadlines, waits and horizon, as generated).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from ortools.sat.python import cp_model
from tensordict import TensorDict

from hybridnet_rl.constants import EXACT
from hybridnet_rl.problem.humans import expected_durations, human_cells
from hybridnet_rl.problem.spec import ProblemError
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import Solver, SolverStatus, register_solver
from hybridnet_rl.solvers.cpsat import (
    _STATUS,
    MAX_SCALED_TIME,
    _as_problem_error,
    _real,
    _stand_in,
    problem_arrays,
    solve_cpsat,
)


@dataclass
class RoundsPlan:
    """A joint plan of ``R`` rounds for one problem (local task and agent ids).

    Attributes:
        status: CP-SAT's verdict on the joint model (optimal, feasible, unknown).
        rounds: per round the ``(task, agent)`` list: the planned executed tasks first, each group
            by start time (empty lists when no plan was found).
        feasible: ``[R]`` whether the plan meets every deadline in that round.
        objective: planned sum of adjusted makespans (``nan`` without a plan).
        bound: CP-SAT's proven lower bound on that sum (``nan`` where none).
        wall_time: seconds to build and solve the model.
    """

    status: SolverStatus
    rounds: list[list[tuple[int, int]]]
    feasible: np.ndarray
    objective: float
    bound: float
    wall_time: float


def _integral(values: np.ndarray, what: str) -> np.ndarray:
    finite = values[np.isfinite(values)]
    if finite.size and (np.abs(finite - np.round(finite)) > 1e-9).any():
        raise ProblemError(f"cpsat-rounds needs integer {what}")
    if finite.size and np.abs(finite).max() > MAX_SCALED_TIME:
        raise ProblemError(f"{what} too large for CP-SAT (at most {MAX_SCALED_TIME})")
    return values


@_as_problem_error
def solve_rounds(
    tables: np.ndarray,
    deadline: np.ndarray,
    waits: list[tuple[int, int, float]],
    horizon: float,
    time_limit: float = 10.0,
    num_workers: int = 1,
    seed: int = 0,
    hint_limit: float = 0.0,
    deterministic_limit: float | None = None,
) -> RoundsPlan:
    """Solve the joint ``R``-round model of one problem (see the module docstring).

    Args:
        tables: ``[R, N, M]`` integer durations: ``tables[c, i, a]`` is agent ``a``'s duration of
            task ``i`` after ``c`` more executions of it than now (constant for robots). Round
            ``r`` looks up ``c`` = the executions the plan gives that pair in rounds ``< r``.
        deadline: ``[N]`` absolute deadlines, ``inf`` where none.
        waits: ``(i, j, w)``: task ``i`` starts at least ``w`` after task ``j`` finishes.
        horizon: latest allowed finish, and the value of an infeasible round.
        time_limit: seconds for the whole model.
        num_workers, seed: CP-SAT's search workers and random seed.
        hint_limit: seconds (out of ``time_limit``) for the one-round CP-SAT solves of a myopic
            plan, which is the hint (0: none; see :func:`_round_pass`). Where it meets every
            deadline and no plan with an infeasible round can beat it (the horizon plus the
            other rounds' lower bounds is at least its total), every round is fixed feasible:
            exact, and a much smaller search.
        deterministic_limit: also stop the joint search after this much CP-SAT deterministic
            time (machine-independent work units; see :func:`solve_cpsat`).
    """
    tic = time.perf_counter()
    rounds, n, m = tables.shape
    size = np.rint(_integral(np.asarray(tables, dtype=np.float64), "durations")).astype(np.int64)
    if (size < 1).any():
        raise ProblemError("durations must be at least 1")
    _integral(np.asarray(deadline, dtype=np.float64), "deadlines")
    gaps = [(int(i), int(j), int(round(w))) for i, j, w in waits]
    _integral(np.array([w for *_, w in waits], dtype=np.float64), "waits")
    hz = int(round(float(_integral(np.array([horizon], dtype=np.float64), "horizon")[0])))
    # Tasks outside E may run past the horizon; no earliest-start time exceeds this.
    ub = hz + int(size.max(0).max(1).sum()) + sum(max(g, 0) for *_, g in gaps)
    model = cp_model.CpModel()
    x, ex, starts, finishes, e_all, feas, mks, cuts = [], [], [], [], [], [], [], []
    counts = np.zeros((n, m), dtype=object)  # linear expressions: executions so far
    sized: dict[tuple[int, int, int, int], object] = {}  # (round, task, agent, size) -> literal
    myopic, lower = _round_pass(size, deadline, waits, horizon, hint_limit)
    for r in range(rounds):
        s = [model.new_int_var(0, ub, f"s{r}_{i}") for i in range(n)]
        f = [model.new_int_var(0, ub, f"f{r}_{i}") for i in range(n)]
        e = [model.new_bool_var(f"e{r}_{i}") for i in range(n)]
        xr = [[model.new_bool_var(f"x{r}_{i}_{a}") for a in range(m)] for i in range(n)]
        cut = [model.new_int_var(0, ub, f"cut{r}_{a}") for a in range(m)]
        ok = model.new_bool_var(f"feasible{r}")
        mk = model.new_int_var(0, hz, f"makespan{r}")
        loads = [[] for _ in range(m)]
        intervals = [[] for _ in range(m)]
        exr = []
        for i in range(n):
            model.add_exactly_one(xr[i])
            row = []
            for a in range(m):
                # One optional fixed-size interval per duration the pair can have this round
                # (its practice counts so far, grouped by their table entry), so the load is
                # linear in literals and every interval has a fixed size; one variable-size
                # interval over an element constraint proved no more on generated small problems.
                values = sorted({int(v) for v in size[: r + 1, i, a]})
                if len(values) == 1:
                    options = [(values[0], xr[i][a])]
                else:
                    count = model.new_int_var(0, r, f"n{r}_{i}_{a}")
                    model.add(count == counts[i, a])
                    options = []
                    for v in values:
                        lit = model.new_bool_var(f"w{r}_{i}_{a}_{v}")
                        allowed = [c for c in range(r + 1) if int(size[c, i, a]) == v]
                        model.add_linear_expression_in_domain(
                            count, cp_model.Domain.from_values(allowed)
                        ).only_enforce_if(lit)
                        options.append((v, lit))
                    model.add(sum(lit for _, lit in options) == xr[i][a])
                for v, lit in options:
                    if len(options) > 1:
                        sized[r, i, a, v] = lit
                    name = f"iv{r}_{i}_{a}_{v}"
                    intervals[a].append(
                        model.new_optional_fixed_size_interval_var(s[i], v, lit, name)
                    )
                    model.add(f[i] == s[i] + v).only_enforce_if(lit)
                    loads[a].append(v * lit)
                both = model.new_bool_var(f"ex{r}_{i}_{a}")
                model.add_bool_and([xr[i][a], e[i]]).only_enforce_if(both)
                model.add_bool_or([~xr[i][a], ~e[i], both])
                # E comes first on every agent: its tasks end by the cut, the others start after
                model.add(f[i] <= cut[a]).only_enforce_if(both)
                model.add(s[i] >= cut[a]).only_enforce_if([xr[i][a], ~e[i]])
                row.append(both)
            exr.append(row)
            due = min(hz, int(deadline[i])) if math.isfinite(deadline[i]) else hz
            model.add(f[i] <= due).only_enforce_if(e[i])
            model.add(mk >= f[i]).only_enforce_if(ok)
        for a in range(m):
            model.add_no_overlap(intervals[a])
            # an agent's load bounds the makespan (helps the bound, as in solve_cpsat)
            model.add(mk >= sum(loads[a])).only_enforce_if(ok)
        for i, j, gap in gaps:
            model.add(s[i] >= f[j] + gap)
        for i in range(n):
            model.add_implication(ok, e[i])
        model.add_bool_or([ok] + [~v for v in e])
        model.add(mk == 0).only_enforce_if(~ok)
        for i in range(n):
            for a in range(m):
                counts[i, a] = counts[i, a] + exr[i][a]
        x.append(xr)
        ex.append(exr)
        starts.append(s)
        finishes.append(f)
        e_all.append(e)
        cuts.append(cut)
        feas.append(ok)
        mks.append(mk)
    model.minimize(sum(mks) + sum(hz * (1 - ok) for ok in feas))
    floor = np.minimum(lower, hz)
    for r in range(rounds):  # no round's value is below its learning lower bound
        model.add(mks[r] + hz * (1 - feas[r]) >= int(floor[r]))
    if myopic is not None:
        total = sum(value for value, _ in myopic)
        if all(sched is not None for _, sched in myopic) and (
            hz + floor.sum() - floor.max() >= total
        ):
            # a plan with an infeasible round costs at least this, the myopic plan no more:
            # the optimum meets every deadline in every round
            for ok in feas:
                model.add(ok == 1)
        _add_rounds_hint(model, myopic, size, (x, starts, finishes, e_all, feas, sized, mks, cuts))
    invalid = model.validate()
    if invalid:
        raise ProblemError(f"CP-SAT rejects the model: {invalid}")
    solver = cp_model.CpSolver()
    left = float(time_limit) - (time.perf_counter() - tic)
    solver.parameters.max_time_in_seconds = max(0.01, left)
    solver.parameters.num_workers = int(num_workers)
    solver.parameters.random_seed = int(seed)
    if deterministic_limit is not None:
        solver.parameters.max_deterministic_time = float(deterministic_limit)
    code = solver.solve(model)
    if code == cp_model.MODEL_INVALID:
        raise ProblemError(f"CP-SAT rejects the model: {solver.solution_info()}")
    status = _STATUS[code]
    bound = float(solver.best_objective_bound)
    if status == SolverStatus.INFEASIBLE or not math.isfinite(bound):
        bound = float("nan")
    found = status in (SolverStatus.OPTIMAL, SolverStatus.FEASIBLE)
    hinted = myopic is not None and all(sched is not None for _, sched in myopic)
    if hinted and (not found or solver.objective_value > sum(v for v, _ in myopic)):
        # CP-SAT may drop a hint (it does not repair it, see solve_cpsat's repair_hint) and end
        # worse than the myopic plan: that plan is then the better one found
        plans = [
            [(int(i), int(agent[i])) for i in np.lexsort((np.arange(n), start))]
            for _, (agent, start) in myopic
        ]
        value = float(sum(v for v, _ in myopic))
        status = SolverStatus.OPTIMAL if bound >= value else SolverStatus.FEASIBLE
        wall = time.perf_counter() - tic
        return RoundsPlan(status, plans, np.ones(rounds, bool), value, bound, wall)
    if not found:
        empty = [[] for _ in range(rounds)]
        wall = time.perf_counter() - tic
        return RoundsPlan(status, empty, np.zeros(rounds, bool), math.nan, bound, wall)
    plans = []
    for r in range(rounds):
        agent = [next(a for a in range(m) if solver.boolean_value(x[r][i][a])) for i in range(n)]
        s = [solver.value(v) for v in starts[r]]
        f = [solver.value(v) for v in finishes[r]]
        done = [solver.boolean_value(v) for v in e_all[r]]
        order = sorted(range(n), key=lambda i: (not done[i], s[i], f[i], i))
        plans.append([(i, agent[i]) for i in order])
    feasible = np.array([solver.boolean_value(v) for v in feas])
    return RoundsPlan(
        status,
        plans,
        feasible,
        float(solver.objective_value),
        bound,
        time.perf_counter() - tic,
    )


def _round_pass(size, deadline, waits, horizon, limit):
    """A myopic plan and every round's lower bound, from one-round CP-SAT solves.

    Returns ``(myopic, lower)``: ``myopic`` per round ``(value, (agent, start))``: round 1's
    CP-SAT schedule (half of ``limit``), then each round re-solved warm-started from the last
    round's schedule, which is kept where the re-solve finds nothing better (practice only
    shortens durations, so its start times stay valid and its deadlines met); ``None``
    schedules where round 1 has none, and ``None`` overall when ``limit`` is 0. ``lower[r]``
    bounds any feasible round-``r`` makespan: round 1's proven bound, and for every round the
    larger of the longest task and the mean agent load, each pair at its shortest duration
    so far.
    """
    rounds, n, m = size.shape
    lower = np.zeros(rounds)
    for r in range(rounds):
        best = size[: r + 1].min(0)
        lower[r] = max(best.min(1).max(), math.ceil(best.min(1).sum() / m))
    if limit <= 0:
        return None, lower
    first = limit / 2 if rounds > 1 else limit
    res = solve_cpsat(size[0].astype(np.float64), deadline, waits, horizon, time_limit=first)
    if res.status == SolverStatus.INFEASIBLE:
        lower[0] = math.inf
    elif math.isfinite(res.bound):
        lower[0] = max(lower[0], math.ceil(res.bound - 1e-9))
    if not res.pairs:
        return [(float(horizon), None)] * rounds, lower
    agent = np.array([a for _, a in sorted(res.pairs)])
    start = np.rint(res.start).astype(np.int64)
    count = np.zeros((n, m), dtype=np.int64)
    tasks = np.arange(n)
    myopic = []
    for r in range(rounds):
        dur = size[count, tasks[:, None], np.arange(m)[None, :]]
        kept = float((start + dur[tasks, agent]).max())
        if r:  # re-solve warm-started from the last round's schedule; keep it if no better
            res = solve_cpsat(
                dur.astype(np.float64),
                deadline,
                waits,
                horizon,
                time_limit=(limit - first) / (rounds - 1),
                hint=(agent, start.astype(np.float64)),
            )
            if res.pairs and res.objective < kept:
                agent = np.array([a for _, a in sorted(res.pairs)])
                start = np.rint(res.start).astype(np.int64)
                kept = float(res.objective)
        myopic.append((kept, (agent, start)))
        count[tasks, agent] += 1
    return myopic, lower


def _add_rounds_hint(model, myopic, size, variables) -> None:
    """Hint the myopic plan (a round without a schedule: infeasible, nothing executed)."""
    x, starts, finishes, executed, feas, sized, mks, cuts = variables
    rounds, n, m = size.shape
    count = np.zeros((n, m), dtype=np.int64)
    for r, (_, sched) in enumerate(myopic):
        model.add_hint(feas[r], sched is not None)
        if sched is None:
            for i in range(n):
                model.add_hint(executed[r][i], False)
            continue
        agent, start = sched
        ends = []
        for i in range(n):
            a = int(agent[i])
            begin = int(round(start[i]))
            ends.append(begin + int(size[count[i, a], i, a]))
            model.add_hint(executed[r][i], True)
            model.add_hint(starts[r][i], begin)
            model.add_hint(finishes[r][i], ends[-1])
            for b in range(m):
                model.add_hint(x[r][i][b], b == a)
            v = int(size[count[i, a], i, a])
            for (rr, ii, aa, vv), lit in sized.items():
                if rr == r and ii == i:
                    model.add_hint(lit, aa == a and vv == v)
            count[i, a] += 1
        model.add_hint(mks[r], max(ends))
        for a in range(m):
            model.add_hint(cuts[r][a], max(ends))


def planning_tables(td: TensorDict, dur: torch.Tensor, rounds: int) -> torch.Tensor:
    """``[R, B, N, M]`` planned durations after ``c = 0..R-1`` more executions of each pair.

    ``c = 0`` is ``dur`` (what the scheduler observes now, the estimator's output); later entries
    add the learning curve's change from the current repetitions (the problem's curve parameters,
    what the estimator models), floored at 1. Without estimator noise ``dur`` equals the expected
    durations and the tables are the environment's own durations.
    """
    humans = human_cells(td)
    now = expected_durations(td)
    out = []
    for c in range(rounds):
        later = expected_durations(td, repetitions=td["repetitions"] + c)
        step = torch.where(humans, (dur + later - now).clamp_min(1.0), dur)
        out.append(step)
    return torch.stack(out)


class _RoundsPlanner(Solver):
    """Shared part of ``cpsat-rounds`` and ``cpsat-rolling``: the joint plans of a batch."""

    def __init__(
        self,
        time_limit: float = 10.0,
        num_workers: int = 1,
        horizon: int | None = None,
        hint_share: float = 0.2,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        if self.semantics != EXACT:
            raise ValueError(
                f"{type(self).name} plans for learning, which only the exact "
                "semantics has (humans never learn under the reference one)"
            )
        if not time_limit > 0 or num_workers < 1 or not 0 <= hint_share < 1:
            raise ValueError(
                "time_limit must be positive, num_workers at least 1 and hint_share in [0, 1)"
            )
        if horizon is not None and (
            isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1
        ):
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        self.time_limit = float(time_limit)
        self.num_workers = int(num_workers)
        self.horizon = int(horizon) if horizon is not None else self.settings.rounds
        self.hint_share = float(hint_share)
        #: one record per joint plan made (problem index within its batch, round, outcome)
        self.plan_log: list[dict] = []

    def _plan(self, td: TensorDict, dur: torch.Tensor, length: int) -> tuple[torch.Tensor, list]:
        """``[length, B, N, 2]`` planned schedules of every problem and their plans."""
        b, n = td["task_mask"].shape
        tables = planning_tables(td, dur, length)
        actions = _stand_in(td, dur).unsqueeze(0).repeat(length, 1, 1, 1)
        plans = []
        for idx in range(b):
            tasks, agents = _real(td, idx)
            _, deadline, waits, horizon = problem_arrays(td, dur, idx)
            local = tables[:, idx][:, tasks][:, :, agents].double().numpy()
            try:
                plan = solve_rounds(
                    local,
                    deadline,
                    waits,
                    horizon,
                    self.time_limit,
                    self.num_workers,
                    self.seed,
                    hint_limit=self.hint_share * self.time_limit,
                )
            except ProblemError as err:
                raise ProblemError(f"problem {idx}: {err}") from None
            for r, pairs in enumerate(plan.rounds):
                if pairs:
                    rows = [[int(tasks[i]), int(agents[a])] for i, a in pairs]
                    actions[r, idx, : len(rows)] = torch.tensor(rows)
            plans.append(plan)
            self.plan_log.append(
                {
                    "problem": int(td["problem_index"][idx]),
                    "round": int(td["round"][idx]),
                    "rounds_planned": length,
                    "status": plan.status.name.lower(),
                    "optimal": plan.status == SolverStatus.OPTIMAL,
                    "objective": plan.objective,
                    "bound": plan.bound,
                    "planned_feasible_rounds": int(plan.feasible.sum()),
                    "solve_time": plan.wall_time,
                }
            )
        return actions, plans

    @staticmethod
    def _keys(action, plans, r: int, share: list[float]) -> TensorDict:
        b = action.shape[0]
        status = []
        for plan in plans:
            if plan.status not in (SolverStatus.OPTIMAL, SolverStatus.FEASIBLE):
                status.append(int(plan.status))
            else:  # a planned-infeasible round still has a schedule; the evaluator judges it
                status.append(int(SolverStatus.FEASIBLE if plan.feasible[r] else SolverStatus.NONE))
        plan_status = [int(p.status) for p in plans]
        return TensorDict(
            {
                "action": action,
                "solver_status": torch.tensor(status, dtype=torch.int64),
                "solver_bound": torch.full((b,), math.nan),
                "solve_time": torch.tensor(share, dtype=torch.float32),
                "plan_status": torch.tensor(plan_status, dtype=torch.int64),
                "plan_objective": torch.tensor([p.objective for p in plans], dtype=torch.float64),
                "plan_bound": torch.tensor([p.bound for p in plans], dtype=torch.float64),
            },
            batch_size=[b],
        )


@register_solver("cpsat-rounds")
class CPSATRoundsSolver(_RoundsPlanner):
    """``cpsat-rounds``: plan ``horizon`` rounds in one CP-SAT model, then play the plan.

    At the first round of a batch (``round == 0``) it solves :func:`solve_rounds` per problem on
    the observed durations and the learning curves (:func:`planning_tables`), and returns round
    ``r``'s planned schedule at round ``r``; a run longer than ``horizon`` is planned again every
    ``horizon`` rounds. It writes ``plan_objective`` and ``plan_bound`` (the planned and proven
    lower-bound sums of adjusted makespans over the planned rounds) and ``plan_status``
    (:class:`SolverStatus` of the joint model); ``solver_bound`` stays ``nan``, because the joint
    bound says nothing about one round, and ``solver_status`` is ``FEASIBLE`` for a round the
    plan meets every deadline in, ``NONE`` (judged by the evaluator) for one it does not.
    :attr:`plan_log` keeps one record per plan. ``solve_time`` spreads a plan's time over its
    rounds.

    Args:
        time_limit: seconds per problem for the whole joint model.
        num_workers: CP-SAT search workers.
        horizon: rounds planned jointly (default: the run's, ``settings.rounds``).
        hint_share: share of ``time_limit`` spent on the myopic hint (see :func:`solve_rounds`).
        settings, duration_key: see :class:`~hybridnet_rl.solvers.base.Solver` (only the exact
            semantics).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._actions: torch.Tensor | None = None
        self._plans: list = []
        self._first = 0

    def solve(self, td: TensorDict) -> TensorDict:
        dur = planning_inputs(td, self.duration_key)
        r = int(td["round"][0])
        if not (td["round"] == r).all():
            raise ValueError("cpsat-rounds plays a batch whose problems are all in one round")
        if r == 0 or self._actions is None or r - self._first >= self._actions.shape[0]:
            length = max(1, min(self.horizon, self.settings.rounds - r))
            self._actions, self._plans = self._plan(td, dur, length)
            self._first = r
        k = r - self._first
        length = self._actions.shape[0]
        share = [p.wall_time / length for p in self._plans]
        return self._keys(self._actions[k], self._plans, k, share)


def plan_records(log: list[dict], names: list[str]) -> list[dict]:
    """JSON-ready records of a planner's :attr:`plan_log`, named by problem (``names``)."""
    out = []
    for rec in log:
        row = {"id": names[rec["problem"]], **{k: v for k, v in rec.items() if k != "problem"}}
        for key in ("objective", "bound"):
            row[key] = row[key] if math.isfinite(row[key]) else None
        out.append(row)
    return out


def plan_summary(records: list[dict]) -> dict[str, float]:
    """Totals of the plans made at round 0: proven-optimal share and mean objective and bound
    (sums of adjusted makespans over the planned rounds)."""
    first = [r for r in records if r["round"] == 0]
    if not first:
        return {}
    bounds = [r["bound"] for r in first if r["bound"] is not None]
    values = [r["objective"] for r in first if r["objective"] is not None]
    return {
        "plans_proven_optimal_pct": 100.0 * sum(r["optimal"] for r in first) / len(first),
        "plan_objective_mean": sum(values) / len(values) if values else math.nan,
        "plan_bound_mean": sum(bounds) / len(bounds) if len(bounds) == len(first) else math.nan,
        "plan_solve_time_mean": sum(r["solve_time"] for r in first) / len(first),
    }
