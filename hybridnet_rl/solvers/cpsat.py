"""The ``cpsat`` solver: exact CP-SAT schedules of a batch, the optimality anchor of benchmarks.

It runs :func:`~hybridnet_rl.solvers.cpsat_model.solve_cpsat` on each problem of a TensorDict
batch, writes the schedules in list order with CP-SAT's status, bound and incumbents, and under
the reference semantics finds a list order that passes the reference prefix rule (re-solving
with the rule's conditions where none does).
"""

from __future__ import annotations

import math
import time

import numpy as np
import torch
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
from hybridnet_rl.solvers.cpsat_model import CPSATResult, solve_cpsat
from hybridnet_rl.solvers.reference_order import DEFAULT_MAX_STATES, reference_order


@register_solver("cpsat")
class CPSATSolver(Solver):
    """Exact CP-SAT solver (see :func:`.cpsat_model.solve_cpsat`), one problem at a time.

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
