"""One problem's CP-SAT model and its solve: numpy arrays in, a :class:`CPSATResult` out.

:func:`solve_cpsat` builds the exact scheduling model of one problem (optional intervals per
task and agent, no overlap per agent, waits, deadlines, the horizon, the makespan objective),
optionally with the reference prefix rule's necessary conditions and a solution hint, and runs
CP-SAT on it. The TensorDict side (batches, padding, the reference list order) is the
``cpsat`` solver's, :mod:`hybridnet_rl.solvers.cpsat`; the multi-round model of ``cpsat-rounds``
(:mod:`hybridnet_rl.solvers.rounds_model`) shares the status table and the range checks.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from ortools.sat.python import cp_model

from hybridnet_rl.outcomes import SolverStatus
from hybridnet_rl.problem.spec import ProblemError

#: CP-SAT's status codes as :class:`SolverStatus`.
CP_STATUS = {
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


def as_problem_error(solve: Callable[..., CPSATResult]) -> Callable[..., CPSATResult]:
    """OR-Tools' own range and type checks (OverflowError, TypeError) as one ProblemError."""

    @functools.wraps(solve)
    def checked(*args, **kwargs) -> CPSATResult:
        try:
            return solve(*args, **kwargs)
        except (OverflowError, TypeError) as err:
            raise ProblemError(f"CP-SAT cannot represent this problem: {err}") from None

    return checked


@as_problem_error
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
    status = CP_STATUS[code]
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
