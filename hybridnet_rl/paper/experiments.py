"""Tables I and II: run every row on every scale, against the CP-SAT optimum.

Both tables use the paper-compatible setting: ``semantics="reference"``, ``C = 1`` (each
problem's ``horizon``), best-of-K for policies. Table I is deterministic; its optimum is CP-SAT
on the executed durations. Table II draws human durations on every execution with the noisy
Learning Curve Estimator on; its optimum is *clairvoyant*: CP-SAT per (seed, problem, round) on
that execution's realized durations, which no method can beat.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from tensordict import TensorDict

from hybridnet_rl.constants import SCALES
from hybridnet_rl.evaluation import RunResult
from hybridnet_rl.outcomes import SolverStatus, found_schedule
from hybridnet_rl.paper.published import TABLE_I, TABLE_II, Table
from hybridnet_rl.paper.runs import Runner, Stat, aggregate, clairvoyant_optimum, fingerprint
from hybridnet_rl.paper.settings import (
    NOT_TRAINED,
    PAPER_SETTINGS,
    PaperSettings,
    Row,
    RunSpec,
    cpsat_spec,
)
from hybridnet_rl.paper.tables import Line

#: Table II's setting: Table I's (the paper-compatible one) with stochastic humans and noise.
STOCHASTIC_SETTINGS = PAPER_SETTINGS.replace(stochastic=True, estimator_noise=True)
Log = Callable[[str], None]
#: Our numbers of one row on one scale: ``measure(row, scale, spec) -> {metric: Stat}``.
Measure = Callable[[Row, str, RunSpec], dict[str, Stat]]


@dataclass
class TableResult:
    """A built table: its lines, the optimum per scale, and per-scale notes."""

    lines: list[Line]
    optimum: dict[str, dict[str, Stat]]
    notes: dict[str, str] = field(default_factory=dict)
    cpsat: dict[str, RunResult] = field(default_factory=dict)


def status_counts(status: torch.Tensor) -> str:
    """``optimal 180, infeasible 20``: the solver statuses of a run's executions."""
    counts = torch.bincount(status.flatten(), minlength=len(SolverStatus))
    return ", ".join(
        f"{SolverStatus(i).name.lower()} {int(c)}" for i, c in enumerate(counts) if c > 0
    )


def _cpsat_note(result: RunResult) -> str:
    """Status counts, plus the CP-SAT schedules the reference prefix rule rejects."""
    rejected = int((found_schedule(result.solver_status) & ~result.feasible).sum())
    note = status_counts(result.solver_status)
    if rejected:
        note += (
            f" ({rejected} exactly feasible CP-SAT schedules fail the reference prefix rule, "
            "which times unscheduled tasks with their shortest file duration; they count as "
            "infeasible and have no optimum)"
        )
    return note


def optimum_stats(result: RunResult) -> dict[str, Stat]:
    """The CP-SAT run's feasibility (the ceiling) and adjusted makespan, as table cells."""
    s = result.summary()
    return {key: (s[key], None) for key in ("feasibility_pct", "adjusted_makespan")}


def table_lines(rows: list[Row], published: Table, measure: Measure) -> list[Line]:
    """One :class:`Line` per row: ``measure`` on every scale the row is defined for, the
    paper's numbers beside, :data:`NOT_TRAINED` where a policy row has no checkpoint."""
    lines = []
    for row in rows:
        line = Line(row.label, paper=published.get(row.paper_key or "", {}))
        for scale in row.scales:
            spec = row.spec(scale)
            if spec is None:
                line.ours[scale] = NOT_TRAINED
                continue
            line.ours[scale] = measure(row, scale, spec)
            line.runs[scale] = spec.describe()
        lines.append(line)
    return lines


def table_i(
    sets: dict[str, TensorDict], rows: list[Row], settings: PaperSettings, runner: Runner, log: Log
) -> TableResult:
    """Deterministic human proficiency: every row on every scale it is defined for."""
    cpsat: dict[str, RunResult] = {}
    optimum: dict[str, torch.Tensor] = {}
    for scale in SCALES:
        log(f"Table I: CP-SAT optimum on {scale}")
        spec = cpsat_spec(settings.cpsat_time_limit, settings.cpsat_deterministic)
        cpsat[scale] = runner.run(spec, sets[scale])[0]
        optimum[scale] = cpsat[scale].optimum()

    def measure(row: Row, scale: str, spec: RunSpec) -> dict[str, Stat]:
        log(f"Table I: {row.label} on {scale} ({spec.describe()})")
        results = runner.run(spec, sets[scale], PAPER_SETTINGS)
        stats = aggregate([r.summary(optimum[scale]) for r in results])
        if row.exclude_stalls and "adjusted_makespan_excluding_stalls" in stats:
            stats["adjusted_makespan"] = stats["adjusted_makespan_excluding_stalls"]
        return stats

    lines = table_lines(rows, TABLE_I, measure)
    notes = {scale: _cpsat_note(cpsat[scale]) for scale in SCALES}
    opt = {scale: optimum_stats(cpsat[scale]) for scale in SCALES}
    return TableResult(lines, opt, notes, cpsat)


class Clairvoyant:
    """CP-SAT optima on realized durations, computed once per distinct draw.

    Every method run with the same seed sees the same draws (the environment's generator is
    seeded per chunk and draws the same shapes whatever the schedules), so the bound of a
    (seed, round) is shared by all rows; it is looked up by the realized durations' content.
    """

    def __init__(
        self, problems: TensorDict, time_limit: float, runner: Runner, deterministic: bool = False
    ) -> None:
        self.problems = problems
        self.time_limit = time_limit
        self.deterministic = deterministic
        self.runner = runner
        self.by_draw: dict[str, RunResult] = {}

    def bound(self, realized: torch.Tensor) -> RunResult:
        key = fingerprint(realized)
        if key not in self.by_draw:
            self.by_draw[key] = clairvoyant_optimum(
                self.problems,
                realized,
                self.time_limit,
                PAPER_SETTINGS,
                self.runner,
                deterministic=self.deterministic,
            )
        return self.by_draw[key]

    def optimum(self, result: RunResult) -> torch.Tensor:
        """``[P, R]`` clairvoyant optimum of every execution of ``result``."""
        rounds = range(result.makespan.shape[1])
        bounds = [self.bound(result.realized_durations[:, r]) for r in rounds]
        return torch.cat([b.optimum() for b in bounds], dim=1)


def table_ii(
    sets: dict[str, TensorDict], rows: list[Row], settings: PaperSettings, runner: Runner, log: Log
) -> TableResult:
    """Stochastic human proficiency with the noisy estimator; clairvoyant optimum per draw."""
    limit, deterministic = settings.clairvoyant_time_limit, settings.cpsat_deterministic
    bounds = {scale: Clairvoyant(sets[scale], limit, runner, deterministic) for scale in SCALES}

    def measure(row: Row, scale: str, spec: RunSpec) -> dict[str, Stat]:
        log(f"Table II: {row.label} on {scale} ({spec.describe()})")
        results = runner.run(spec, sets[scale], STOCHASTIC_SETTINGS)
        log(f"Table II: clairvoyant CP-SAT for {row.label} on {scale}")
        return aggregate([r.summary(bounds[scale].optimum(r)) for r in results])

    lines = table_lines(rows, TABLE_II, measure)
    optimum, notes = {}, {}
    for scale, clair in bounds.items():
        draws = list(clair.by_draw.values())
        if not draws:
            continue
        optimum[scale] = {
            key: value
            for key, value in aggregate([d.summary() for d in draws]).items()
            if key in ("feasibility_pct", "adjusted_makespan")
        }
        status = torch.cat([d.solver_status for d in draws])
        notes[scale] = f"{len(draws)} draws: {status_counts(status)}"
    return TableResult(lines, optimum, notes)
