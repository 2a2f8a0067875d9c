"""Exact scheduling with OR-Tools CP-SAT: the optimality anchor of every benchmark."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from ortools.sat.python import cp_model
from tensordict import TensorDict

from hybridnet_rl.outcomes import SolverStatus, found_schedule
from hybridnet_rl.problem.schedule import (
    earliest_start_order,
    evaluate_schedule,
    file_minimum,
    per_task,
)
from hybridnet_rl.problem.spec import ProblemError
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import Solver, register_solver
from hybridnet_rl.solvers.reference_order import DEFAULT_MAX_STATES, reference_order

_STATUS = {
    cp_model.OPTIMAL: SolverStatus.OPTIMAL,
    cp_model.FEASIBLE: SolverStatus.FEASIBLE,
    cp_model.INFEASIBLE: SolverStatus.INFEASIBLE,
    cp_model.UNKNOWN: SolverStatus.UNKNOWN,
}
_EPS = 1e-6
#: Largest scaled time the model accepts. CP-SAT works in 64-bit integers and sums durations
#: (agent loads) and times, so far smaller than 2**63 keeps every sum exact.
MAX_SCALED_TIME: int = 2**40


@dataclass
class CPSATResult:
    """Outcome of one CP-SAT solve (times in the problem's units, not the scaled integers).

    Attributes:
        status: optimal, feasible, infeasible or unknown.
        pairs: ``(task, agent)`` list sorted by CP-SAT start time, then finish, then task id;
            empty when no schedule was found.
        start, finish: ``[N]`` CP-SAT's times (``nan`` when no schedule was found). They meet
            every constraint but need not be the earliest: a task off the critical path may
            start later than it could.
        objective: makespan of the schedule found (``nan`` if none).
        bound: proven lower bound on the makespan (``nan`` when infeasible or when CP-SAT
            proved none).
        wall_time: seconds spent building and solving the model.
        incumbents: ``(seconds, makespan, bound)`` at every improving solution, seconds counted
            like ``wall_time`` (from the start of the model's construction).
    """

    status: SolverStatus
    pairs: list[tuple[int, int]]
    start: np.ndarray
    finish: np.ndarray
    objective: float
    bound: float
    wall_time: float
    incumbents: list[tuple[float, float, float]] = field(default_factory=list)


class _Incumbents(cp_model.CpSolverSolutionCallback):
    """Records ``(seconds since tic, objective, bound)`` of every solution CP-SAT reports."""

    def __init__(self, tic: float, scale: float) -> None:
        super().__init__()
        self.tic, self.scale = tic, scale
        self.log: list[tuple[float, float, float]] = []

    def on_solution_callback(self) -> None:
        self.log.append(
            (
                time.perf_counter() - self.tic,
                self.objective_value / self.scale,
                self.best_objective_bound / self.scale,
            )
        )


def _scaled(values: np.ndarray, what: str) -> None:
    """Raise :class:`ProblemError` unless scaled ``values`` fit CP-SAT's integers."""
    finite = values[np.isfinite(values)]
    if np.isnan(values).any() or (finite.size and np.abs(finite).max() > MAX_SCALED_TIME):
        raise ProblemError(
            f"{what} too large for CP-SAT (scaled times must be finite and at most "
            f"{MAX_SCALED_TIME}; lower time_scale or rescale the problem)"
        )


def _as_problem_error(solve: Callable[..., CPSATResult]) -> Callable[..., CPSATResult]:
    """OR-Tools' own range and type checks (OverflowError, TypeError) as one ProblemError."""

    @functools.wraps(solve)
    def checked(*args, **kwargs) -> CPSATResult:
        try:
            return solve(*args, **kwargs)
        except (OverflowError, TypeError) as err:
            raise ProblemError(f"CP-SAT cannot represent this problem: {err}") from None

    return checked


@_as_problem_error
def solve_cpsat(
    dur: np.ndarray,
    deadline: np.ndarray,
    waits: list[tuple[int, int, float]],
    horizon: float,
    time_limit: float = 20.0,
    num_workers: int = 1,
    seed: int = 0,
    time_scale: float = 1.0,
    hint: tuple[np.ndarray, np.ndarray] | None = None,
    max_makespan: float | None = None,
    deterministic_limit: float | None = None,
    probing_level: int | None = None,
    prefix_minimum: np.ndarray | None = None,
    repair_hint: bool = False,
    lns_only: bool = False,
) -> CPSATResult:
    """Solve one problem to optimality (or until ``time_limit``) with CP-SAT.

    Model: per (task, agent) an optional interval of that agent's duration, exactly one agent
    per task, no overlap per agent, ``s_i >= f_j + w`` for each wait, ``f_i <= d_i`` for each
    deadline, every time within ``[0, horizon]``, and minimise the makespan ``max_i f_i``. The
    model grows linearly in tasks x agents plus waits, so it stays compact at 200 tasks.

    CP-SAT needs integers: times are multiplied by ``time_scale`` and durations rounded to the
    nearest integer (at least 1), deadlines and the horizon rounded down and waits rounded up, so
    a schedule of the integer model also satisfies the real constraints up to the duration
    rounding. With integer data (all shipped sets) and ``time_scale=1`` the model is exact.

    Args:
        dur: ``[N, M]`` planning durations of the real tasks and agents.
        deadline: ``[N]`` absolute deadlines, ``inf`` where none.
        waits: ``(i, j, w)``: task ``i`` starts at least ``w`` after task ``j`` finishes.
        horizon: latest allowed finish.
        time_limit: seconds per problem.
        num_workers: CP-SAT search workers (1 is deterministic for a given ``seed`` as long as
            the wall-clock ``time_limit`` does not stop it).
        seed: CP-SAT random seed.
        time_scale: multiplier applied to every time before rounding.
        hint: ``(agent [N], start [N])`` of a known schedule, given to CP-SAT as a solution hint
            (``nan`` starts are left unhinted). It need not be feasible.
        max_makespan: if given, only schedules with at most this makespan count.
        deterministic_limit: also stop after this much CP-SAT *deterministic time* (work in
            machine-independent units, not seconds): with one worker, a search stopped by it
            ends in the same state on every run, unlike one stopped by the clock.
        probing_level: CP-SAT's ``cp_model_probing_level`` (``None``: its default, 2). Probing
            in presolve helps proofs but on 200-task models it can use the whole of a short
            time limit before the search starts; 0 turns it off.
        prefix_minimum: ``[N]`` the file minimum each unscheduled task is charged under the
            reference prefix rule. If given, the model also demands what every schedule with
            an order passing that rule meets (see :func:`_add_prefix_rule`), so an infeasible
            model proves that no schedule passes it. The added order literals and shadow times
            grow quadratically in tasks (about 3 s more on a 42-task problem).
        repair_hint: CP-SAT's ``repair_hint`` for a ``hint``. OR-Tools 9.15 with one worker
            has aborted the whole process (``Check failed: heuristics.fixed_search != nullptr``)
            with it on, at short time limits on generated XL problems (EDF's infeasible
            schedule as the hint, limits near 0.6 s; and within ``hybridnet-search`` with a
            feasible hint). Hence off by default: without it no abort has been seen, but
            CP-SAT may drop the hint or stay near it (``cpsat-edf`` measured worse schedules
            with EDF's unrepaired hint than without a hint, so it gives none by default).
        lns_only: improve the ``hint`` by CP-SAT's large-neighbourhood search alone
            (``use_lns_only``, its subsolvers interleaved on the workers, and presolve probing
            off unless ``probing_level`` says otherwise). It needs a complete hint and finds
            nothing without a feasible one; it proves no more than the presolve's bound. With
            one worker the complete search runs no LNS at all, and on 100-task problems it
            barely moves from a good hint within a second, where LNS does.

    Raises:
        ProblemError: a time is too large (or not finite) for CP-SAT's integers, or CP-SAT
            rejects the model.
    """
    if lns_only and hint is None:
        raise ValueError("lns_only improves a hint: give one")
    tic = time.perf_counter()
    n, m = dur.shape
    _scaled(dur * time_scale, "durations")
    _scaled(np.array([horizon * time_scale]), "the horizon")
    _scaled(deadline * time_scale, "deadlines")
    _scaled(np.array([w for *_, w in waits], dtype=np.float64) * time_scale, "waits")
    size = np.maximum(np.rint(dur * time_scale), 1).astype(np.int64)
    ub = int(math.floor(horizon * time_scale + _EPS))
    if max_makespan is not None:
        ub = min(ub, int(math.floor(max_makespan * time_scale + _EPS)))
    if ub < 0:
        raise ProblemError(f"horizon must be non-negative, got {horizon}")
    model = cp_model.CpModel()
    start = [model.new_int_var(0, ub, f"s{i}") for i in range(n)]
    end = [model.new_int_var(0, ub, f"f{i}") for i in range(n)]
    present = [[model.new_bool_var(f"x{i}_{a}") for a in range(m)] for i in range(n)]
    per_agent: list[list] = [[] for _ in range(m)]
    for i in range(n):
        for a in range(m):
            # Each interval ends at its own affine end; sharing end[i] among a task's optional
            # intervals of different sizes makes CP-SAT 9.15 report wrong optima (a 6-task
            # case in tests/test_cpsat.py claims 46 "optimal" where 44 is feasible).
            iv = model.new_optional_interval_var(
                start[i], int(size[i, a]), start[i] + int(size[i, a]), present[i][a], f"iv{i}_{a}"
            )
            model.add(end[i] == start[i] + int(size[i, a])).only_enforce_if(present[i][a])
            per_agent[a].append(iv)
        model.add_exactly_one(present[i])
        if math.isfinite(deadline[i]):
            model.add(end[i] <= int(math.floor(deadline[i] * time_scale + _EPS)))
    for a in range(m):
        model.add_no_overlap(per_agent[a])
    for i, j, w in waits:
        model.add(start[int(i)] >= end[int(j)] + int(math.ceil(w * time_scale - _EPS)))
    if prefix_minimum is not None:
        _add_prefix_rule(
            model, prefix_minimum, deadline, waits, (start, end), present, size, time_scale
        )
    makespan = model.new_int_var(0, ub, "makespan")
    model.add_max_equality(makespan, end)
    # Each agent's load bounds the makespan; CP-SAT's relaxation of no-overlap over optional
    # intervals misses this, and without it the lower bound stalls with one worker.
    for a in range(m):
        model.add(makespan >= sum(int(size[i, a]) * present[i][a] for i in range(n)))
    model.minimize(makespan)
    if hint is not None:
        _add_hint(model, hint, (start, end, makespan), present, size, time_scale)
    invalid = model.validate()
    if invalid:
        raise ProblemError(f"CP-SAT rejects the model: {invalid}")

    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = float(time_limit)
    solver.parameters.num_workers = int(num_workers)
    solver.parameters.random_seed = int(seed)
    if deterministic_limit is not None:
        solver.parameters.max_deterministic_time = float(deterministic_limit)
    if lns_only:
        solver.parameters.use_lns_only = True
        solver.parameters.interleave_search = True
        if probing_level is None:
            probing_level = 0  # probing serves proofs, which LNS does not make
    if probing_level is not None:
        solver.parameters.cp_model_probing_level = int(probing_level)
    if hint is not None and repair_hint:
        # Without repair CP-SAT often abandons a complete, feasible hint on the first conflict.
        solver.parameters.repair_hint = True
    incumbents = _Incumbents(tic, time_scale)
    code = solver.solve(model, incumbents)
    if code == cp_model.MODEL_INVALID:
        raise ProblemError(f"CP-SAT rejects the model: {solver.solution_info()}")
    status = _STATUS[code]
    found = status in (SolverStatus.OPTIMAL, SolverStatus.FEASIBLE)
    s = np.full(n, np.nan)
    f = np.full(n, np.nan)
    pairs: list[tuple[int, int]] = []
    objective = float("nan")
    bound = float(solver.best_objective_bound) / time_scale
    if status == SolverStatus.INFEASIBLE or not math.isfinite(bound):
        bound = float("nan")
    if found:
        s = np.array([solver.value(v) for v in start], dtype=np.float64)
        agent = [next(a for a in range(m) if solver.boolean_value(present[i][a])) for i in range(n)]
        f = s + dur[np.arange(n), agent]
        s_int = s.astype(np.int64)
        f_int = s_int + size[np.arange(n), agent]
        order = sorted(range(n), key=lambda i: (s_int[i], f_int[i], i))
        pairs = [(i, agent[i]) for i in order]
        s, f = s / time_scale, f / time_scale
        objective = float(solver.objective_value) / time_scale
    return CPSATResult(
        status, pairs, s, f, objective, bound, time.perf_counter() - tic, incumbents.log
    )


def _add_prefix_rule(model, lo, deadline, waits, times, present, size, time_scale) -> None:
    """Constraints every schedule with an order passing the reference prefix rule meets.

    In any order, a task ``i`` is still unscheduled while the tasks before it on its agent are
    listed, so it is charged its file minimum ``lo_i`` after each such task ``j`` it waits on:
    ``f'_j + w_ij + lo_i`` must meet ``i``'s deadline, and the deadlines of the tasks waiting on
    ``i``. ``f'_j`` is bounded below by shadow times ``sigma``: along the agent's sequence (same
    order as the schedule), after the static earliest finishes ``g`` of the waited-on tasks
    (waits only, each task its shorter executed or file duration). Only agents on which ``i``
    runs faster than ``lo_i`` need this; elsewhere the schedule's own constraints imply it.
    """
    start, end = times
    n, m = size.shape
    lo_int = np.maximum(np.rint(np.asarray(lo) * time_scale), 1).astype(np.int64)
    short = np.minimum(lo_int, size.min(1))  # a lower bound on any task's duration in a prefix
    edges = [(int(i), int(j), int(math.ceil(w * time_scale - _EPS))) for i, j, w in waits]
    # latest finish a task may have in any prefix: its deadline, and its waiting tasks' less
    # their waits and shortest durations; g: its earliest finish in any prefix (waits only)
    late = np.floor(np.asarray(deadline, dtype=np.float64) * time_scale + _EPS)
    g = short.copy()
    for _ in range(n):  # longest paths over the waits (acyclic in any feasible problem)
        grown, late_grown = g.copy(), late.copy()
        for i, j, gap in edges:
            grown[i] = max(grown[i], g[j] + gap + short[i])
            late_grown[j] = min(late_grown[j], late[i] - gap - short[i])
        if np.array_equal(grown, g) and np.array_equal(late_grown, late):
            break
        g, late = grown, late_grown
    rules = [
        (i, j, gap, a)
        for i, j, gap in edges
        for a in range(m)
        if size[i, a] < lo_int[i] and math.isfinite(late[i])
    ]
    if not rules:
        return
    sigma = [model.new_int_var(0, MAX_SCALED_TIME, f"sigma{t}") for t in range(n)]
    for i, j, gap in edges:
        model.add(sigma[i] >= int(g[j]) + gap)
        for a in range(m):  # a waited-on task earlier on the same agent is listed, executed
            both = [present[i][a], present[j][a]]
            model.add(sigma[i] >= sigma[j] + int(size[j, a]) + gap).only_enforce_if(both)
    for k in range(n):
        for t in range(k + 1, n):
            first = model.new_bool_var(f"b{k}_{t}")
            for a in range(m):
                both = [present[k][a], present[t][a]]
                model.add(end[k] <= start[t]).only_enforce_if([*both, first])
                model.add(end[t] <= start[k]).only_enforce_if([*both, ~first])
                model.add(sigma[t] >= sigma[k] + int(size[k, a])).only_enforce_if([*both, first])
                model.add(sigma[k] >= sigma[t] + int(size[t, a])).only_enforce_if([*both, ~first])
    for i, j, gap, a in rules:
        due = int(late[i]) - int(lo_int[i]) - gap - int(size[j, a])
        model.add(sigma[j] <= due).only_enforce_if([present[i][a], present[j][a]])


def _add_hint(model, hint, times, present, size, time_scale: float) -> None:
    """Hint every variable the hinted schedule fixes; a complete hint is tried first."""
    start, end, makespan = times
    agent, hint_start = hint
    finishes = []
    for i, a in enumerate(np.asarray(agent).tolist()):
        for b, var in enumerate(present[i]):
            model.add_hint(var, b == a)
        if a >= 0 and math.isfinite(hint_start[i]):
            s = int(round(hint_start[i] * time_scale))
            model.add_hint(start[i], s)
            model.add_hint(end[i], s + int(size[i, a]))
            finishes.append(s + int(size[i, a]))
    if len(finishes) == len(start):
        model.add_hint(makespan, max(finishes))


@register_solver("cpsat")
class CPSATSolver(Solver):
    """Exact CP-SAT solver (see :func:`solve_cpsat`), one problem at a time.

    Besides ``action`` it writes ``solver_status`` (optimal / feasible / infeasible / unknown,
    or ``NO_ORDER`` / ``ORDER_CAP``, below), ``solver_bound`` (the proven makespan lower bound,
    ``nan`` where CP-SAT proved none), ``solve_time`` (wall seconds per problem) and
    ``solver_incumbents`` ``[B, T, 3]``: ``(seconds, makespan, bound)`` of every improving
    solution, ``nan``-padded, so one run gives the whole anytime curve up to ``time_limit``.

    Where CP-SAT found no schedule (proven infeasible, or out of time) the ``action`` rows are a
    stand-in (tasks in id order on their fastest agent) that only keeps the batch well formed:
    :func:`~hybridnet_rl.outcomes.found_schedule` is False there, and the evaluation counts
    such problems as CP-SAT's failures, never with another method's schedule.

    A schedule is listed by the earliest start times of its agent sequences (then finish, then
    task id): every agent's sequence is kept and a task comes after the tasks it waits on. Under
    ``semantics="reference"`` an order must also pass the reference prefix rule; where the
    start-time order does not, :func:`~hybridnet_rl.solvers.reference_order.reference_order`
    searches the orders of the same schedule (same agent sequences, times and makespan). Where
    none passes, CP-SAT solves again with the rule's necessary conditions added: if that model
    is infeasible, the status is ``INFEASIBLE`` (no schedule passes the rule, proven);
    otherwise its schedules are searched in turn. Where none of theirs passes either the status
    is ``NO_ORDER``, where the last search stopped at ``max_order_states`` states
    ``ORDER_CAP``: CP-SAT has a schedule, but not one the reference rule accepts, so the
    problem counts as given up, never as feasible.

    Args:
        time_limit: seconds per problem.
        num_workers: CP-SAT search workers.
        time_scale: see :func:`solve_cpsat` (1 is exact for integer data).
        max_order_states: cap on the reference-order search per problem.
        order_retries: CP-SAT re-solves with the prefix rule's conditions (the first with
            ``seed``, the others with further seeds and the makespan capped at the first
            re-solve's) when no order of a schedule passes the reference rule.
        deterministic_limit: see :func:`solve_cpsat` (``None``: the wall-clock limit only).
        probing_level: see :func:`solve_cpsat` (``None``: CP-SAT's default).
        repair_hint: see :func:`solve_cpsat`.
        lns_only: see :func:`solve_cpsat`; :meth:`solve` then needs a ``hint``.
        duration_key, semantics, seed: see :class:`~hybridnet_rl.solvers.base.Solver`.
    """

    def __init__(
        self,
        time_limit: float = 20.0,
        num_workers: int = 1,
        time_scale: float = 1.0,
        max_order_states: int = DEFAULT_MAX_STATES,
        order_retries: int = 2,
        deterministic_limit: float | None = None,
        probing_level: int | None = None,
        repair_hint: bool = False,
        lns_only: bool = False,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        if order_retries < 0:
            raise ValueError(f"order_retries must be >= 0, got {order_retries}")
        if time_limit <= 0 or num_workers < 1 or time_scale <= 0 or max_order_states < 1:
            raise ValueError(
                "time_limit and time_scale must be positive, num_workers and max_order_states >= 1"
            )
        self.time_limit = time_limit
        self.num_workers = num_workers
        self.time_scale = time_scale
        self.max_order_states = max_order_states
        self.order_retries = order_retries
        self.deterministic_limit = deterministic_limit
        self.probing_level = probing_level
        self.repair_hint = repair_hint
        self.lns_only = lns_only

    def solve(self, td: TensorDict, hint: torch.Tensor | None = None) -> TensorDict:
        """Solve every problem of ``td``; ``hint`` is an optional ``[B, N, 2]`` schedule."""
        if self.lns_only and hint is None:
            raise ValueError("lns_only improves a hint: give one")
        dur = planning_inputs(td, self.duration_key)
        b = td.batch_size[0]
        hint_times = None if hint is None else self._hint_times(td, hint, dur)
        action = _stand_in(td, dur)
        status = torch.zeros(b, dtype=torch.int64)
        bound = torch.full((b,), float("nan"))
        wall = torch.zeros(b)
        logs = []
        for idx in range(b):
            one_hint = None
            if hint_times is not None:
                one_hint = _local_hint(hint_times, idx, *_real(td, idx))
            res, rows = self._solve_one(td, dur, idx, self.seed, one_hint)
            status[idx], bound[idx], wall[idx] = int(res.status), res.bound, res.wall_time
            logs.append(res.incumbents)
            if rows is not None:
                action[idx] = rows
        found = found_schedule(status)
        if found.any():
            action[found] = earliest_start_order(td[found], action[found], dur[found])
        if self.semantics == "reference":
            for idx in found.nonzero().flatten().tolist():
                tic = time.perf_counter()
                action[idx], status[idx], bound[idx] = self._reference_order(
                    td, dur, idx, action[idx], status[idx], bound[idx]
                )
                wall[idx] += time.perf_counter() - tic
        return TensorDict(
            {
                "action": action,
                "solver_status": status,
                "solver_bound": bound,
                "solve_time": wall,
                "solver_incumbents": _pad_logs(logs),
            },
            batch_size=td.batch_size,
        )

    def _solve_one(
        self,
        td: TensorDict,
        dur: torch.Tensor,
        idx: int,
        seed: int,
        hint: tuple[np.ndarray, np.ndarray] | None = None,
        max_makespan: float | None = None,
        prefix_rule: bool = False,
    ) -> tuple[CPSATResult, torch.Tensor | None]:
        """CP-SAT on problem ``idx``: its result and its ``[N, 2]`` schedule (``None``: none)."""
        tasks, agents = _real(td, idx)
        try:
            res = solve_cpsat(
                *problem_arrays(td, dur, idx),
                time_limit=self.time_limit,
                num_workers=self.num_workers,
                seed=seed,
                time_scale=self.time_scale,
                hint=hint,
                max_makespan=max_makespan,
                deterministic_limit=self.deterministic_limit,
                probing_level=self.probing_level,
                prefix_minimum=(
                    file_minimum(td[idx : idx + 1])[0][tasks].double().numpy()
                    if prefix_rule
                    else None
                ),
                repair_hint=self.repair_hint,
                lns_only=self.lns_only and not prefix_rule,
            )
        except ProblemError as err:
            raise ProblemError(f"problem {idx}: {err}") from None
        if not res.pairs:
            return res, None
        rows = torch.full((td["task_mask"].shape[1], 2), -1, dtype=torch.int64)
        rows[: len(res.pairs)] = torch.tensor(
            [[int(tasks[i]), int(agents[a])] for i, a in res.pairs]
        )
        return res, rows

    def _reference_order(self, td, dur, idx, action, status, bound):
        """An order of problem ``idx``'s schedule passing the prefix rule, re-solving if needed.

        When no order of CP-SAT's schedule passes, CP-SAT is run again with the prefix rule's
        necessary conditions added (:func:`solve_cpsat`'s ``prefix_minimum``). Where that model
        is infeasible, no schedule of the problem passes the rule: the status is
        ``INFEASIBLE``, proven. Otherwise the orders of its schedule are searched, and further
        runs with other seeds (``order_retries`` runs in all), makespan capped at the first
        re-solve's, look for another schedule as good. Every run's bound holds for the
        reference rule: its schedules are among those of the exact model and of the extended one.
        """
        one, one_dur = td[idx : idx + 1], dur[idx : idx + 1]
        cap = None
        for retry in range(self.order_retries + 1):
            if retry:
                res, rows = self._solve_one(
                    td, dur, idx, self.seed + retry - 1, max_makespan=cap, prefix_rule=True
                )
                if res.status == SolverStatus.INFEASIBLE and cap is None:
                    proven = torch.tensor(int(SolverStatus.INFEASIBLE))
                    return action, proven, torch.tensor(math.nan)
                if rows is None:
                    continue
                action = earliest_start_order(one, rows[None], one_dur)[0]
                if cap is None:
                    done = evaluate_schedule(one, action[None], durations=one_dur, validate=False)
                    cap = float(done["makespan"][0])
                status = torch.tensor(int(SolverStatus.FEASIBLE))
                best = float(np.nanmax([float(bound), res.bound, -math.inf]))
                bound = torch.tensor(best if math.isfinite(best) else math.nan)
            ordered, passes, capped = reference_order(
                one, action[None], one_dur, self.max_order_states
            )
            if passes[0]:
                done = evaluate_schedule(one, ordered, durations=one_dur, validate=False)
                if float(bound) >= float(done["makespan"][0]):
                    status = torch.tensor(int(SolverStatus.OPTIMAL))  # proven by either run
                return ordered[0], status, bound
        failed = SolverStatus.ORDER_CAP if capped[0] else SolverStatus.NO_ORDER
        return action, torch.tensor(int(failed)), bound

    def _hint_times(self, td: TensorDict, hint: torch.Tensor, dur: torch.Tensor) -> torch.Tensor:
        """``[B, N, 2]`` per task: hinted agent (``-1`` unlisted) and earliest start time."""
        res = evaluate_schedule(td, hint, "exact", durations=dur)
        # Padding rows (task -1) must not land on task 0: that dropped task 0's hint.
        agent = per_task(hint[..., 0].long(), hint[..., 1].long(), -1)
        return torch.stack((agent.double(), res["start_time"].double()), -1)


def problem_arrays(
    td: TensorDict, dur: torch.Tensor, idx: int
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, float]], float]:
    """Problem ``idx``'s real part in local ids: durations, deadlines, waits and horizon."""
    tasks, agents = _real(td, idx)
    wait_idx = td["wait_mask"][idx][tasks][:, tasks].nonzero().tolist()
    wait_val = td["wait"][idx][tasks][:, tasks]
    return (
        dur[idx][tasks][:, agents].double().numpy(),
        td["deadline"][idx][tasks].double().numpy(),
        [(i, j, float(wait_val[i, j])) for i, j in wait_idx],
        float(td["horizon"][idx]),
    )


def _real(td: TensorDict, idx: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Problem ``idx``'s real task and agent ids."""
    return td["task_mask"][idx].nonzero().squeeze(1), td["agent_mask"][idx].nonzero().squeeze(1)


def _local_hint(hint_times, idx, tasks, agents) -> tuple[np.ndarray, np.ndarray]:
    """One problem's hint in the solver's local task and agent numbering."""
    local = {int(a): k for k, a in enumerate(agents.tolist())}
    agent = hint_times[idx, tasks, 0].long().tolist()
    return np.array([local.get(a, -1) for a in agent]), hint_times[idx, tasks, 1].numpy()


def _stand_in(td: TensorDict, dur: torch.Tensor) -> torch.Tensor:
    """Tasks in id order, each on its fastest agent: a well-formed stand-in, never a result."""
    masked = dur.masked_fill(~td["agent_mask"][:, None, :], float("inf"))
    order = torch.arange(dur.shape[1]).expand(dur.shape[:2])
    action = torch.stack((order, masked.argmin(-1)), -1)
    # padding tasks come last in a problem batch, so listing by id leaves the -1 rows at the end
    return action.masked_fill(~td["task_mask"][..., None], -1)


def _pad_logs(logs: list[list[tuple[float, float, float]]]) -> torch.Tensor:
    length = max([len(log) for log in logs] + [1])
    out = torch.full((len(logs), length, 3), float("nan"), dtype=torch.float64)
    for idx, log in enumerate(logs):
        if log:
            out[idx, : len(log)] = torch.tensor(log, dtype=torch.float64)
    return out
