"""One definition of every reported metric, shared by all methods.

All functions take per-(problem, round) tensors of the same shape (any shape; ``[P]`` or
``[P, R]``). The *value* of one execution is its makespan if feasible, else the horizon (the
reference ``max_deadline`` with ``C = 1``); the adjusted makespan is the mean value.
"""

from __future__ import annotations

import math

import torch

from hybridnet_rl import outcomes
from hybridnet_rl.outcomes import Outcome


def execution_value(
    makespan: torch.Tensor, feasible: torch.Tensor, horizon: torch.Tensor
) -> torch.Tensor:
    """Makespan where feasible, else the horizon (per execution)."""
    return torch.where(feasible, makespan.double(), horizon.double().expand_as(makespan))


def feasibility_pct(feasible: torch.Tensor) -> float:
    """Percentage of feasible executions over problems x rounds."""
    return 100.0 * feasible.double().mean().item()


def adjusted_makespan(
    makespan: torch.Tensor,
    feasible: torch.Tensor,
    horizon: torch.Tensor,
    stalled: torch.Tensor | None = None,
    exclude_stalled: bool = False,
) -> float:
    """Mean execution value; stalled problems count as infeasible unless excluded on request.

    ``exclude_stalled=True`` reproduces the reference EDF script, which drops problems on which
    its dispatcher stalls from the average (they still count as infeasible for feasibility %).
    """
    value = execution_value(makespan, feasible, horizon)
    if exclude_stalled and stalled is not None:
        value = value[~stalled.expand_as(value)]
    return value.mean().item() if value.numel() else math.nan


def feasible_makespan(makespan: torch.Tensor, feasible: torch.Tensor) -> float:
    """Mean makespan over feasible executions only (``nan`` if there are none)."""
    return makespan.double()[feasible].mean().item() if feasible.any() else math.nan


def gap_to_optimum_pct(
    makespan: torch.Tensor,
    feasible: torch.Tensor,
    horizon: torch.Tensor,
    optimum: torch.Tensor,
) -> float:
    """Mean relative gap (%) of the execution value to the optimal makespan.

    Only executions whose problem has a known optimum (finite ``optimum``) count; infeasible
    executions count with the horizon as their value.
    """
    optimum = optimum.double().expand_as(makespan)
    known = torch.isfinite(optimum)
    if not known.any():
        return math.nan
    value = execution_value(makespan, feasible, horizon)
    return (100.0 * (value[known] - optimum[known]) / optimum[known]).mean().item()


def gap_to_bound_pct(
    makespan: torch.Tensor,
    feasible: torch.Tensor,
    horizon: torch.Tensor,
    bound: torch.Tensor,
) -> float:
    """Mean relative gap (%) of the execution value to a proven lower bound on the makespan.

    The same measure as :func:`gap_to_optimum_pct`, against the bound: executions without a
    finite positive bound are left out, infeasible ones count with the horizon as their value.
    """
    bound = bound.double().expand_as(makespan)
    return gap_to_optimum_pct(makespan, feasible, horizon, bound.where(bound > 0, math.nan))


def feasibility_vs_ceiling_pct(feasible: torch.Tensor, solvable: torch.Tensor) -> float:
    """Feasibility as a percentage of the proven ceiling (share not proven infeasible)."""
    ceiling = solvable.double().expand_as(feasible).mean().item()
    return 100.0 * feasible.double().mean().item() / ceiling if ceiling > 0 else math.nan


def summarize(
    makespan: torch.Tensor,
    feasible: torch.Tensor,
    horizon: torch.Tensor,
    runtime_s: torch.Tensor | None = None,
    outcome: torch.Tensor | None = None,
    optimum: torch.Tensor | None = None,
    solvable: torch.Tensor | None = None,
    bound: torch.Tensor | None = None,
) -> dict[str, float]:
    """Every metric of one method on one problem set, under the keys the CLI writes.

    ``outcome`` (each execution's :class:`~hybridnet_rl.outcomes.Outcome` code) adds the count
    of every outcome (:func:`hybridnet_rl.outcomes.count`), and the adjusted makespan without
    stalled executions where a dispatcher stalled; ``bound`` (proven lower bounds, ``nan``
    where none) adds ``gap_to_bound_pct`` where any positive bound is known.
    """
    summary = {
        "feasibility_pct": feasibility_pct(feasible),
        "adjusted_makespan": adjusted_makespan(makespan, feasible, horizon),
        "feasible_makespan": feasible_makespan(makespan, feasible),
        "executions": int(feasible.numel()),
    }
    stalled = None if outcome is None else outcome == Outcome.STALLED
    if stalled is not None and stalled.any():
        summary["adjusted_makespan_excluding_stalls"] = adjusted_makespan(
            makespan, feasible, horizon, stalled, exclude_stalled=True
        )
    if optimum is not None:
        summary["gap_to_optimum_pct"] = gap_to_optimum_pct(makespan, feasible, horizon, optimum)
    if solvable is not None:
        summary["feasibility_vs_ceiling_pct"] = feasibility_vs_ceiling_pct(feasible, solvable)
    if outcome is not None:
        summary.update(outcomes.count(outcome.expand_as(feasible)))
    if bound is not None and (torch.isfinite(bound) & (bound > 0)).any():
        summary["gap_to_bound_pct"] = gap_to_bound_pct(makespan, feasible, horizon, bound)
    if runtime_s is not None:
        summary["runtime_per_problem_s"] = runtime_s.double().mean().item()
    return summary
