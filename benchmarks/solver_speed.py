"""Solver speed: seconds per problem for every solver and scale, and CP-SAT's time-limit accuracy.

    python benchmarks/solver_speed.py [--count 20] [--limits 0.5,2] [--out FILE]

Per-problem time is the solver's own ``solve_time`` where it reports one, else the batch wall
time divided by the batch size. Solvers that schedule the whole batch at once (random, EDF, the
GA) can only report that batch mean, so they have no per-problem maximum ("–"). The time-limit
rows solve problems too hard to finish within the limit (generated large / 100-task problems)
and report the largest observed wall time as a multiple of the limit.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import torch
from _tables import add_row, emit

from hybridnet_rl.constants import SCALES
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.solvers import SolverStatus, get_solver

SOLVERS = ("random", "edf", "edf-reference", "genetic", "cpsat")


def per_problem_seconds(name: str, td, **kwargs) -> tuple[float, float | None, torch.Tensor]:
    """(mean, max) seconds per problem and the solver statuses. A solver that schedules the
    whole batch at once reports its batch time divided by the batch size for every problem (or
    nothing): its per-problem max equals the mean by construction, so it is ``None`` here."""
    solver = get_solver(name, **kwargs)
    start = time.perf_counter()
    out = solver(td.clone())
    wall = time.perf_counter() - start
    own = out["solve_time"]
    if not torch.isfinite(own).all():
        return wall / td.batch_size[0], None, out["solver_status"]
    batched = td.batch_size[0] > 1 and bool((own == own[0]).all())
    return float(own.mean()), None if batched else float(own.max()), out["solver_status"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20, help="problems per scale")
    parser.add_argument("--limits", default="0.5,2", help="CP-SAT time limits to check (s)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    lines = [
        f"Seconds per problem, {args.count} generated problems per scale (seed 0), 1 torch thread,",
        "CP-SAT with its default 20 s limit and 1 worker. max: the slowest problem, for the "
        "solvers that time each problem (edf-reference, cpsat); random, edf and genetic schedule "
        "the whole batch at once, so only their mean (batch time / batch size) exists: –.",
        "",
        "| solver | " + " | ".join(f"{s} mean | {s} max" for s in SCALES) + " |",
        "|---|" + "---|---|" * len(SCALES),
    ]
    problems = {s: get_generator(s, seed=0)(args.count) for s in SCALES}
    for name in SOLVERS:
        cells = []
        for scale in SCALES:
            mean, worst, _ = per_problem_seconds(name, problems[scale])
            cells += [f"{mean:.4f}", "–" if worst is None else f"{worst:.4f}"]
        add_row(lines, f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "CP-SAT time limit (problems with 100 tasks, 4 robots + 4 humans, that do not finish):",
        "",
        "| limit (s) | problems | stopped by the limit | max wall (s) | max wall / limit |",
        "|---|---|---|---|---|",
    ]
    hard = get_generator("large", seed=1, num_tasks=(100, 100), num_robots=4, num_humans=4)(4)
    for limit in (float(v) for v in args.limits.split(",")):
        _, worst, status = per_problem_seconds("cpsat", hard, time_limit=limit)
        stopped = int(
            ((status != SolverStatus.OPTIMAL) & (status != SolverStatus.INFEASIBLE)).sum()
        )
        ratio = worst / limit if limit > 0 else math.nan
        add_row(
            lines, f"| {limit:g} | {hard.batch_size[0]} | {stopped} | {worst:.3f} | {ratio:.3f} |"
        )
    emit(lines, args.out)


if __name__ == "__main__":
    main()
