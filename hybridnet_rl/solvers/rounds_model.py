"""The joint CP-SAT model of several rounds of one problem (the model of ``cpsat-rounds``).

One CP-SAT model covers ``R`` rounds of a problem. In round ``r`` a human's duration of task
``j`` is the learning curve (truncated as the environment truncates it) at the number of times
that human executed ``j`` in the model's earlier rounds: one optional fixed-size interval per
duration the pair can have by then, each allowed only at the practice counts that give it (a
table constraint over the count). The objective is the sum of the rounds' *adjusted makespans*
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
:mod:`hybridnet_rl.problem.reward`), the reference semantics (where humans never learn), and
non-integer data (it needs integer durations, deadlines, waits and horizon, as generated).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from ortools.sat.python import cp_model

from hybridnet_rl.outcomes import SolverStatus
from hybridnet_rl.problem.spec import ProblemError
from hybridnet_rl.solvers.cpsat_model import (
    CP_STATUS,
    MAX_SCALED_TIME,
    as_problem_error,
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
        fallback: the joint search found no plan, or none better than the myopic plan it was
            hinted with, and ``rounds`` is that myopic plan (one-round CP-SAT schedules).
    """

    status: SolverStatus
    rounds: list[list[tuple[int, int]]]
    feasible: np.ndarray
    objective: float
    bound: float
    wall_time: float
    fallback: bool = False

    @property
    def found(self) -> bool:
        """Whether the plan has a schedule for its rounds (joint, or the myopic fallback)."""
        return any(self.rounds)


def _integral(values: np.ndarray, what: str) -> np.ndarray:
    finite = values[np.isfinite(values)]
    if finite.size and (np.abs(finite - np.round(finite)) > 1e-9).any():
        raise ProblemError(f"cpsat-rounds needs integer {what}")
    if finite.size and np.abs(finite).max() > MAX_SCALED_TIME:
        raise ProblemError(f"{what} too large for CP-SAT (at most {MAX_SCALED_TIME})")
    return values


@as_problem_error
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
    # (round, task) -> its (agent, size, literal) options, where a pair has several sizes
    sized: dict[tuple[int, int], list[tuple[int, int, object]]] = {}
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
                        sized.setdefault((r, i), []).append((a, v, lit))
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
    hinted = myopic is not None and all(sched is not None for _, sched in myopic)
    myopic_total = sum(value for value, _ in myopic) if myopic is not None else math.nan
    if myopic is not None:
        if hinted and hz + floor.sum() - floor.max() >= myopic_total:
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
    status = CP_STATUS[code]
    bound = float(solver.best_objective_bound)
    if status == SolverStatus.INFEASIBLE or not math.isfinite(bound):
        bound = float("nan")
    found = status in (SolverStatus.OPTIMAL, SolverStatus.FEASIBLE)
    if hinted and (not found or solver.objective_value > myopic_total):
        # CP-SAT may drop a hint (it does not repair it, see solve_cpsat's repair_hint) and end
        # worse than the myopic plan: that plan is then the better one found
        plans = [
            [(int(i), int(agent[i])) for i in np.lexsort((np.arange(n), start))]
            for _, (agent, start) in myopic
        ]
        value = float(myopic_total)
        status = SolverStatus.OPTIMAL if bound >= value else SolverStatus.FEASIBLE
        wall = time.perf_counter() - tic
        return RoundsPlan(status, plans, np.ones(rounds, bool), value, bound, wall, fallback=True)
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
            for aa, vv, lit in sized.get((r, i), ()):
                model.add_hint(lit, aa == a and vv == v)
            count[i, a] += 1
        model.add_hint(mks[r], max(ends))
        for a in range(m):
            model.add_hint(cuts[r][a], max(ends))
