"""The ``cpsat-rounds`` solver: plan every round of a run in one CP-SAT model, then play it.

The model is :func:`~hybridnet_rl.solvers.rounds_model.solve_rounds` (what it covers, and what
not, is said there); this module feeds it a batch's planning durations
(:func:`planning_tables`), keeps the plans and writes their schedules round by round, and holds
the planner base shared with ``cpsat-rolling`` (:mod:`hybridnet_rl.solvers.rolling`).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict

from hybridnet_rl.constants import EXACT
from hybridnet_rl.outcomes import SolverStatus
from hybridnet_rl.problem.humans import moved_estimates
from hybridnet_rl.problem.spec import ProblemError
from hybridnet_rl.solvers._common import planning_inputs
from hybridnet_rl.solvers.base import Solver, register_solver
from hybridnet_rl.solvers.cpsat import _real, _stand_in, problem_arrays
from hybridnet_rl.solvers.edf import edf_schedule
from hybridnet_rl.solvers.rounds_model import RoundsPlan, solve_rounds

__all__ = ["CPSATRoundsSolver", "RoundsPlan", "planning_tables", "solve_rounds"]


def planning_tables(td: TensorDict, dur: torch.Tensor, rounds: int) -> torch.Tensor:
    """``[R, B, N, M]`` planned durations after ``c = 0..R-1`` more executions of each pair.

    ``c = 0`` is ``dur`` (what the scheduler observes now, the estimator's output); later entries
    add the learning curve's change from the current repetitions (the problem's curve parameters,
    what the estimator models), floored at 1. Without estimator noise ``dur`` equals the expected
    durations and the tables are the environment's own durations.
    """
    return torch.stack([moved_estimates(td, dur, td["repetitions"] + c) for c in range(rounds)])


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

    def _round_and_length(self, td: TensorDict) -> tuple[int, int]:
        """The batch's round and the rounds a plan made now covers (``horizon``, fewer near the
        end of the run, at least 1)."""
        r = int(td["round"][0])
        if not (td["round"] == r).all():
            raise ValueError(f"{type(self).name} plays a batch whose problems are all in one round")
        return r, max(1, min(self.horizon, self.settings.rounds - r))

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
                    # what is played: the joint plan, the myopic CP-SAT plan it was hinted
                    # with (no joint plan, or none better), or EDF round by round (neither)
                    "fallback": plan.fallback or not plan.found,
                    "played": _played(plan),
                    "solve_time": plan.wall_time,
                }
            )
        return actions, plans

    def _keys(
        self, td: TensorDict, dur: torch.Tensor, action, plans, r: int, share: list[float]
    ) -> TensorDict:
        b = action.shape[0]
        status = []
        lost = [idx for idx, plan in enumerate(plans) if not plan.found]
        if lost:  # no plan at all: EDF on what is observed this round, never a stand-in
            action = action.clone()
            action[lost] = edf_schedule(td, dur)["action"][lost]
        for plan in plans:
            if not plan.found:  # EDF's schedule; the evaluator judges it
                status.append(int(SolverStatus.NONE))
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


def _played(plan: RoundsPlan) -> str:
    if not plan.found:
        return "edf"
    return "myopic-cpsat" if plan.fallback else "joint"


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
    rounds. It is never worse than the myopic plan when the joint search fails: where CP-SAT
    finds no joint plan, or none better than the myopic CP-SAT plan it was hinted with, it plays
    that myopic plan; where that has no schedule either, EDF's schedule of each round (judged by
    the evaluator, ``solver_status`` ``NONE``). The plan's record says so (``fallback``,
    ``played``).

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
        r, length = self._round_and_length(td)
        if r == 0 or self._actions is None or r - self._first >= self._actions.shape[0]:
            self._actions, self._plans = self._plan(td, dur, length)
            self._first = r
        k = r - self._first
        planned = self._actions.shape[0]
        share = [p.wall_time / planned for p in self._plans]
        return self._keys(td, dur, self._actions[k], self._plans, k, share)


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
