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
from hybridnet_rl.humans import expected_durations, human_cells
from hybridnet_rl.problem import ProblemError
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
        hint_limit: seconds (out of ``time_limit``) for a myopic hint, round by round the
            single-round CP-SAT optimum of the durations its earlier rounds leave (0: none).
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
    x, ex, starts, finishes, e_all, feas, mks = [], [], [], [], [], [], []
    counts = np.zeros((n, m), dtype=object)  # linear expressions: executions so far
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
                lo, hi = int(size[: r + 1, i, a].min()), int(size[: r + 1, i, a].max())
                if lo == hi:
                    dur = lo
                    loads[a].append(lo * xr[i][a])
                else:
                    dur = model.new_int_var(lo, hi, f"d{r}_{i}_{a}")
                    count = model.new_int_var(0, r, f"n{r}_{i}_{a}")
                    model.add(count == counts[i, a])
                    model.add_element(count, [int(v) for v in size[: r + 1, i, a]], dur)
                    # one literal per practice count: the load stays linear, which tightens
                    # CP-SAT's relaxation (the element constraint alone leaves it loose)
                    lits = [model.new_bool_var(f"w{r}_{i}_{a}_{c}") for c in range(r + 1)]
                    model.add(sum(lits) == xr[i][a])
                    for c, lit in enumerate(lits):
                        model.add(count == c).only_enforce_if(lit)
                    loads[a].append(sum(int(size[c, i, a]) * lit for c, lit in enumerate(lits)))
                end = model.new_int_var(0, ub, f"end{r}_{i}_{a}")
                intervals[a].append(
                    model.new_optional_interval_var(s[i], dur, end, xr[i][a], f"iv{r}_{i}_{a}")
                )
                model.add(f[i] == end).only_enforce_if(xr[i][a])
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
        feas.append(ok)
        mks.append(mk)
    model.minimize(sum(mks) + sum(hz * (1 - ok) for ok in feas))
    if hint_limit > 0:
        _myopic_hint(model, size, deadline, waits, horizon, hint_limit, (x, starts, e_all, feas))
    invalid = model.validate()
    if invalid:
        raise ProblemError(f"CP-SAT rejects the model: {invalid}")
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.01, float(time_limit) - (time.perf_counter() - tic))
    solver.parameters.num_workers = int(num_workers)
    solver.parameters.random_seed = int(seed)
    import os
    if os.environ.get("LIN"):
        solver.parameters.linearization_level = int(os.environ["LIN"])
    code = solver.solve(model)
    if code == cp_model.MODEL_INVALID:
        raise ProblemError(f"CP-SAT rejects the model: {solver.solution_info()}")
    status = _STATUS[code]
    bound = float(solver.best_objective_bound)
    if status == SolverStatus.INFEASIBLE or not math.isfinite(bound):
        bound = float("nan")
    if status not in (SolverStatus.OPTIMAL, SolverStatus.FEASIBLE):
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


def _myopic_hint(model, size, deadline, waits, horizon, limit, variables) -> None:
    """Hint the myopic plan: each round CP-SAT's single-round schedule for the durations the
    hinted earlier rounds leave; a round without one is hinted infeasible with nothing run."""
    x, starts, executed, feas = variables
    rounds, n, m = size.shape
    count = np.zeros((n, m), dtype=np.int64)
    cells = np.arange(n)[:, None], np.arange(m)[None, :]
    for r in range(rounds):
        dur = size[count, cells[0], cells[1]].astype(np.float64)
        res = solve_cpsat(dur, deadline, waits, horizon, time_limit=limit / rounds)
        model.add_hint(feas[r], bool(res.pairs))
        if not res.pairs:
            for i in range(n):
                model.add_hint(executed[r][i], False)
            continue
        for i, a in res.pairs:
            model.add_hint(executed[r][i], True)
            model.add_hint(starts[r][i], int(round(res.start[i])))
            for b in range(m):
                model.add_hint(x[r][i][b], b == a)
            count[i, a] += 1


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
        rounds: int | None = None,
        horizon: int | None = None,
        hint_share: float = 0.1,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        if self.semantics != EXACT:
            raise ValueError(f"{type(self).name} plans for learning, which only the exact "
                             "semantics has (humans never learn under the reference one)")
        if not time_limit > 0 or num_workers < 1 or not 0 <= hint_share < 1:
            raise ValueError(
                "time_limit must be positive, num_workers at least 1 and hint_share in [0, 1)"
            )
        for name, value in (("rounds", rounds), ("horizon", horizon)):
            if value is not None and (isinstance(value, bool) or int(value) != value or value < 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if rounds is None and horizon is None:
            raise ValueError("give the rounds to plan: horizon (or the run's rounds)")
        self.time_limit = float(time_limit)
        self.num_workers = int(num_workers)
        self.rounds = None if rounds is None else int(rounds)
        self.horizon = int(horizon) if horizon is not None else int(rounds)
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
        rounds: the run's rounds (``build_method`` fills them in from the run's settings).
        horizon: rounds planned jointly (default: ``rounds``).
        hint_share: share of ``time_limit`` spent on the myopic hint (see :func:`solve_rounds`).
        duration_key, semantics, seed: see :class:`~hybridnet_rl.solvers.base.Solver` (only the
            exact semantics).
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
            length = self.horizon
            if self.rounds is not None:
                length = max(1, min(length, self.rounds - r))
            self._actions, self._plans = self._plan(td, dur, length)
            self._first = r
        k = r - self._first
        length = self._actions.shape[0]
        share = [p.wall_time / length for p in self._plans]
        return self._keys(self._actions[k], self._plans, k, share)
