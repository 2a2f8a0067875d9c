"""Exact scheduling with OR-Tools CP-SAT: the optimality anchor of every benchmark."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from ortools.sat.python import cp_model
from tensordict import TensorDict

from hybridnet_rl.schedule import evaluate_schedule
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import Solver, SolverStatus, found_schedule, register_solver
from hybridnet_rl.solvers.edf import edf_schedule

_STATUS = {
    cp_model.OPTIMAL: SolverStatus.OPTIMAL,
    cp_model.FEASIBLE: SolverStatus.FEASIBLE,
    cp_model.INFEASIBLE: SolverStatus.INFEASIBLE,
    cp_model.UNKNOWN: SolverStatus.UNKNOWN,
    cp_model.MODEL_INVALID: SolverStatus.UNKNOWN,
}
_EPS = 1e-6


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
        bound: proven lower bound on the makespan (``nan`` when infeasible or unknown).
        wall_time: seconds spent building and solving the model.
    """

    status: SolverStatus
    pairs: list[tuple[int, int]]
    start: np.ndarray
    finish: np.ndarray
    objective: float
    bound: float
    wall_time: float


def solve_cpsat(
    dur: np.ndarray,
    deadline: np.ndarray,
    waits: list[tuple[int, int, float]],
    horizon: float,
    time_limit: float = 20.0,
    num_workers: int = 1,
    seed: int = 0,
    time_scale: float = 1.0,
) -> CPSATResult:
    """Solve one problem to optimality (or until ``time_limit``) with CP-SAT.

    Model: per (task, agent) an optional interval of that agent's duration, exactly one agent
    per task, no overlap per agent, ``s_i >= f_j + w`` for each wait, ``f_i <= d_i`` for each
    deadline, ``f_i <= horizon``, and minimise the makespan ``max_i f_i``.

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
        num_workers: CP-SAT search workers (1 is deterministic for a given ``seed``).
        seed: CP-SAT random seed.
        time_scale: multiplier applied to every time before rounding.
    """
    tic = time.perf_counter()
    n, m = dur.shape
    size = np.maximum(np.rint(dur * time_scale), 1).astype(np.int64)
    ub = int(math.floor(horizon * time_scale + _EPS))
    if ub < 0:
        raise ValueError(f"horizon must be non-negative, got {horizon}")
    model = cp_model.CpModel()
    start = [model.new_int_var(0, ub, f"s{i}") for i in range(n)]
    end = [model.new_int_var(0, ub, f"f{i}") for i in range(n)]
    present = [[model.new_bool_var(f"x{i}_{a}") for a in range(m)] for i in range(n)]
    per_agent: list[list] = [[] for _ in range(m)]
    for i in range(n):
        for a in range(m):
            iv = model.new_optional_interval_var(
                start[i], int(size[i, a]), end[i], present[i][a], f"iv{i}_{a}"
            )
            per_agent[a].append(iv)
        model.add_exactly_one(present[i])
        if math.isfinite(deadline[i]):
            model.add(end[i] <= int(math.floor(deadline[i] * time_scale + _EPS)))
    for a in range(m):
        model.add_no_overlap(per_agent[a])
    for i, j, w in waits:
        model.add(start[int(i)] >= end[int(j)] + int(math.ceil(w * time_scale - _EPS)))
    makespan = model.new_int_var(0, ub, "makespan")
    model.add_max_equality(makespan, end)
    # Each agent's load bounds the makespan; CP-SAT's relaxation of no-overlap over optional
    # intervals misses this, and without it the lower bound stalls with one worker.
    for a in range(m):
        model.add(makespan >= sum(int(size[i, a]) * present[i][a] for i in range(n)))
    model.minimize(makespan)

    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = float(time_limit)
    solver.parameters.num_workers = int(num_workers)
    solver.parameters.random_seed = int(seed)
    status = _STATUS[solver.solve(model)]
    found = status in (SolverStatus.OPTIMAL, SolverStatus.FEASIBLE)
    s = np.full(n, np.nan)
    f = np.full(n, np.nan)
    pairs: list[tuple[int, int]] = []
    objective = bound = float("nan")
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
        bound = float(solver.best_objective_bound) / time_scale
    return CPSATResult(status, pairs, s, f, objective, bound, time.perf_counter() - tic)


@register_solver("cpsat")
class CPSATSolver(Solver):
    """Exact CP-SAT solver (see :func:`solve_cpsat`), one problem at a time.

    ``solver_status`` is optimal / feasible / infeasible / unknown, ``solver_bound`` the proven
    makespan lower bound and ``solve_time`` the wall time per problem. Where CP-SAT finds no
    schedule (infeasible or out of time) the EDF schedule is emitted instead, so every problem
    still has a complete schedule for the evaluator; its status says it is not CP-SAT's.

    A CP-SAT schedule is listed by the earliest start times of its agent sequences (then finish,
    then task id). That order keeps every agent's sequence, lists a task after the tasks it waits
    on, and in practice also passes the ``reference`` prefix rule (every optimal schedule of the
    shared small and medium sets does).

    Args:
        time_limit: seconds per problem.
        num_workers: CP-SAT search workers.
        time_scale: see :func:`solve_cpsat` (1 is exact for integer data).
        duration_key, semantics, seed: see :class:`~hybridnet_rl.solvers.base.Solver`.
    """

    def __init__(
        self,
        time_limit: float = 20.0,
        num_workers: int = 1,
        time_scale: float = 1.0,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        if time_limit <= 0 or num_workers < 1 or time_scale <= 0:
            raise ValueError("time_limit and time_scale must be positive, num_workers >= 1")
        self.time_limit = time_limit
        self.num_workers = num_workers
        self.time_scale = time_scale

    def solve(self, td: TensorDict) -> TensorDict:
        dur = planning_inputs(td, self.duration_key)
        b = td.batch_size[0]
        action = edf_schedule(td, dur)["action"]
        status = torch.zeros(b, dtype=torch.int64)
        bound = torch.full((b,), float("nan"))
        wall = torch.zeros(b)
        for idx in range(b):
            tasks = td["task_mask"][idx].nonzero().squeeze(1)
            agents = td["agent_mask"][idx].nonzero().squeeze(1)
            sub = dur[idx][tasks][:, agents].double().numpy()
            wait_idx = td["wait_mask"][idx][tasks][:, tasks].nonzero().tolist()
            wait_val = td["wait"][idx][tasks][:, tasks]
            waits = [(i, j, float(wait_val[i, j])) for i, j in wait_idx]
            res = solve_cpsat(
                sub,
                td["deadline"][idx][tasks].double().numpy(),
                waits,
                float(td["horizon"][idx]),
                time_limit=self.time_limit,
                num_workers=self.num_workers,
                seed=self.seed,
                time_scale=self.time_scale,
            )
            status[idx], bound[idx], wall[idx] = int(res.status), res.bound, res.wall_time
            if res.pairs:
                rows = torch.tensor([[int(tasks[i]), int(agents[a])] for i, a in res.pairs])
                action[idx] = -1
                action[idx, : len(rows)] = rows
        found = found_schedule(status)
        if found.any():
            action[found] = _by_earliest_start(td[found], action[found], dur[found])
        return TensorDict(
            {"action": action, "solver_status": status, "solver_bound": bound, "solve_time": wall},
            batch_size=td.batch_size,
        )


def _by_earliest_start(td: TensorDict, action: torch.Tensor, dur: torch.Tensor) -> torch.Tensor:
    """Reorder feasible schedules by their earliest (left-justified) start, finish, task id."""
    res = evaluate_schedule(td, action, "exact", durations=dur, validate=False)
    task = action[..., 0]
    used = task >= 0
    key = torch.stack(
        [res[k].gather(1, task.clamp(min=0)) for k in ("start_time", "finish_time")], -1
    )
    key = key.double().masked_fill(~used[..., None], float("inf"))
    perm = task.masked_fill(~used, task.shape[1]).argsort(dim=1, stable=True)
    for col in (1, 0):  # least significant key first; stable sorts compose lexicographically
        k = key[..., col].gather(1, perm)
        perm = perm.gather(1, k.argsort(dim=1, stable=True))
    return action.gather(1, perm[..., None].expand_as(action))
