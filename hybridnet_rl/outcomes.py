"""The one outcome vocabulary: what a solver claims, and what an execution came to.

A solver *claims* a :class:`SolverStatus` for the schedule it returns (or for having none); the
evaluator then runs the schedule. :func:`classify` turns the two into one :class:`Outcome` per
execution, and every place that names outcomes uses these names: a record's ``status`` in the
results JSON, the summary's counts (:func:`count`), the label sets' summaries and the printed
lines.
"""

from __future__ import annotations

from enum import IntEnum

import torch


class SolverStatus(IntEnum):
    """What a solver claims about its schedule; ``NONE`` leaves the verdict to the evaluator."""

    NONE = 0
    OPTIMAL = 1
    FEASIBLE = 2
    INFEASIBLE = 3  # proven: no schedule satisfies the constraints
    UNKNOWN = 4  # no schedule found within the limits
    STALLED = 5  # a dispatcher that could not place every task
    NO_ORDER = 6  # a schedule was found, but none of its list orders passes the reference rule
    ORDER_CAP = 7  # a schedule was found; the search for a passing list order hit its cap


#: Statuses of a solver that returned no schedule of its own, with the reason printed for each.
GAVE_UP: dict[SolverStatus, str] = {
    SolverStatus.UNKNOWN: "no schedule within the time limit",
    SolverStatus.NO_ORDER: "no order of its schedule passes the reference prefix rule",
    SolverStatus.ORDER_CAP: "search for an order passing the reference prefix rule capped",
}


def found_schedule(status: torch.Tensor) -> torch.Tensor:
    """Where a solver's ``solver_status`` says it returned a schedule (optimal or feasible)."""
    return (status == SolverStatus.OPTIMAL) | (status == SolverStatus.FEASIBLE)


def no_schedule(status: torch.Tensor) -> torch.Tensor:
    """Where a solver says it has no schedule (proven infeasible, or it gave up)."""
    return (status == SolverStatus.INFEASIBLE) | gave_up(status)


def gave_up(status: torch.Tensor) -> torch.Tensor:
    """Where a solver gave up without a verdict (a status in :data:`GAVE_UP`)."""
    return torch.isin(status, torch.tensor([int(s) for s in GAVE_UP], device=status.device))


class Outcome(IntEnum):
    """What one execution came to; the members partition every set of executions."""

    OPTIMAL = 0  # feasible, and the solver proved its makespan optimal
    FEASIBLE_UNPROVEN = 1  # feasible, without a proof of optimality (every policy, EDF, GA)
    INFEASIBLE = 2  # proven infeasible, or a schedule that broke a constraint
    STALLED = 3  # a dispatcher that could not place every task
    UNKNOWN = 4  # a solver gave up without a schedule (time limit, no passing list order)

    @property
    def label(self) -> str:
        """The name in the results JSON and the summaries (``feasible_unproven``...)."""
        return self.name.lower()


#: Every outcome's label, in code order.
OUTCOMES: tuple[str, ...] = tuple(o.label for o in Outcome)


def classify(feasible: torch.Tensor, solver_status: torch.Tensor) -> torch.Tensor:
    """The :class:`Outcome` code (int64) of each execution.

    A feasible execution is ``optimal`` where the solver claims ``OPTIMAL``, else
    ``feasible_unproven``; an infeasible one is ``stalled`` where a dispatcher stalled,
    ``unknown`` where the solver gave up, else ``infeasible``.
    """
    status = solver_status.expand_as(feasible)
    failed = torch.where(gave_up(status), Outcome.UNKNOWN, Outcome.INFEASIBLE)
    failed = torch.where(status == SolverStatus.STALLED, Outcome.STALLED, failed)
    proven = torch.where(status == SolverStatus.OPTIMAL, Outcome.OPTIMAL, Outcome.FEASIBLE_UNPROVEN)
    return torch.where(feasible, proven, failed).long()


def count(outcome: torch.Tensor) -> dict[str, int]:
    """Executions per outcome label, every label present (they add up to ``outcome.numel()``)."""
    totals = torch.bincount(outcome.flatten().long(), minlength=len(Outcome))
    return {o.label: int(totals[o]) for o in Outcome}
