"""CP-SAT against its time limit: proven-optimal share and gap to the bound on XL / XXL problems.

Each preset runs twice: as drawn, and drawn with no deadlines (every problem feasible).

    python benchmarks/cpsat_time_limit.py [--xl 10] [--xxl 3] [--limits 0.1,1,10] [--workers 1]
        [--probing-level L] [--method cpsat|cpsat-edf]
        [--out benchmarks/results/cpsat_time_limit.md]

``--method cpsat-edf`` starts CP-SAT from EDF's schedule (a solution hint; see
:mod:`hybridnet_rl.solvers.cpsat_edf`).

Every preset's problems (generator seed 0, exact semantics, deterministic durations) are solved
once per time limit. Per limit the table counts the outcomes (:func:`outcomes.count`:
optimal, feasible_unproven, infeasible, unknown; none stalls) and gives the mean gap to
CP-SAT's own proven bound (:func:`metrics.gap_to_bound_pct`), over the problems with a schedule
and over all problems (a problem without a schedule counts with its horizon). A second table
reads the incumbent trajectory of the longest run (CP-SAT's solution callback): what that one
run had found by each shorter limit, against its final bound. The limits are wall-clock seconds,
so the numbers depend on the machine and its load (both are printed with the table).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import torch

from hybridnet_rl import metrics, outcomes
from hybridnet_rl.outcomes import classify, found_schedule
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.problem.spec import problem_batch
from hybridnet_rl.solvers import get_solver

ROOT = Path(__file__).resolve().parents[1]


def solve(td, method: str, limit: float, workers: int, probing: int | None) -> dict:
    """One CP-SAT pass; the outcome counts, gaps and incumbent logs of every problem."""
    solver = get_solver(method, time_limit=limit, num_workers=workers, probing_level=probing)
    out = solver(td.clone())
    res = evaluate_schedule(td, out["action"])
    status, bound = out["solver_status"], out["solver_bound"]
    feasible = res["feasible"] & found_schedule(status)
    horizon = td["horizon"]
    solved = feasible.nonzero().flatten()
    return {
        "counts": outcomes.count(classify(feasible, status)),
        "gap_solved": metrics.gap_to_bound_pct(
            res["makespan"][solved], feasible[solved], horizon[solved], bound[solved]
        ),
        "gap_all": metrics.gap_to_bound_pct(res["makespan"], feasible, horizon, bound),
        "seconds": float(out["solve_time"].mean()),
        "incumbents": out["solver_incumbents"],
        "bound": bound,
    }


def curve(run: dict, limits: list[float]) -> list[tuple[float, int, float]]:
    """``(t, problems with an incumbent by t, mean gap of those incumbents to the final bound)``."""
    log, bound = run["incumbents"], run["bound"].double()
    rows = []
    for t in limits:
        seen = torch.isfinite(log[..., 0]) & (log[..., 0] <= t)
        have = seen.any(-1)
        # the last incumbent by t is the best so far (CP-SAT reports improving solutions only)
        best = torch.where(seen, log[..., 1], math.inf).amin(-1)
        ok = have & torch.isfinite(bound) & (bound > 0)
        gap = (100 * (best[ok] - bound[ok]) / bound[ok]).mean().item() if ok.any() else math.nan
        rows.append((t, int(have.sum()), gap))
    return rows


def fmt(x: float) -> str:
    return "–" if math.isnan(x) else f"{x:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--xl", type=int, default=10, help="XL problems")
    parser.add_argument("--xxl", type=int, default=3, help="XXL problems")
    parser.add_argument("--limits", default="0.1,1,10", help="CP-SAT time limits (s)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument(
        "--probing-level", type=int, default=None, help="CP-SAT probing (default: its own)"
    )
    parser.add_argument("--method", choices=("cpsat", "cpsat-edf"), default="cpsat")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/cpsat_time_limit.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    limits = sorted(float(x) for x in args.limits.split(","))
    tic = time.perf_counter()
    runs: dict[str, dict[float, dict]] = {}
    sizes = {}
    variants = [
        (f"{preset}{label}", preset, count, overrides)
        for preset, count in (("xl", args.xl), ("xxl", args.xxl))
        for label, overrides in (("", {}), (", no deadlines", {"deadline_prob": 0.0}))
        if count > 0
    ]
    for name, preset, count, overrides in variants:
        specs = get_generator(preset, seed=0, **overrides).sample(count)
        sizes[name] = f"{min(s.num_tasks for s in specs)}-{max(s.num_tasks for s in specs)}"
        td = problem_batch(specs)
        runs[name] = {}
        for limit in limits:
            print(f"{name}: {count} problems, {limit:g} s", file=sys.stderr)
            runs[name][limit] = solve(td, args.method, limit, args.workers, args.probing_level)
    load = os.getloadavg()[0]
    lines = [
        "# CP-SAT against its time limit"
        + ("" if args.method == "cpsat" else f" ({args.method}: EDF's schedule as fallback)"),
        "",
        f"`python benchmarks/cpsat_time_limit.py --xl {args.xl} --xxl {args.xxl} "
        f"--limits {args.limits} --workers {args.workers}"
        + ("" if args.probing_level is None else f" --probing-level {args.probing_level}")
        + ("" if args.method == "cpsat" else f" --method {args.method}")
        + "`: generated problems (seed 0; "
        + ", ".join(f"{p} {n} tasks" for p, n in sizes.items())
        + "; *no deadlines*: the same preset drawn with deadline probability 0, so every "
        "problem is feasible and the table shows optimisation, not infeasibility proofs"
        + f"), exact semantics, deterministic durations, {args.workers} CP-SAT worker(s). "
        f"Limits are wall-clock seconds: measured on {os.cpu_count()} CPU cores with load "
        f"average {load:.1f} at the end ({(time.perf_counter() - tic) / 60:.1f} min in all), "
        "so a less loaded machine does more within each limit.",
        "",
        "Outcomes: *optimal* proven, *feasible_unproven* a schedule without proof, "
        "*infeasible* proven infeasible, *unknown* no schedule within the limit. Gap to bound: "
        "mean of "
        "(makespan - bound) / bound over the problems with a schedule, and over all problems "
        "with a bound (a problem without a schedule counts with its horizon).",
        "",
        "| preset | limit (s) | optimal | feasible_unproven | infeasible | unknown "
        "| gap to bound %, solved | gap to bound %, all | solve s / problem |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for preset, by_limit in runs.items():
        for limit, r in by_limit.items():
            c = r["counts"]
            lines.append(
                f"| {preset} | {limit:g} | {c['optimal']} | {c['feasible_unproven']} | "
                f"{c['infeasible']} | {c['unknown']} | {fmt(r['gap_solved'])} | "
                f"{fmt(r['gap_all'])} | {r['seconds']:.2f} |"
            )
    longest = limits[-1]
    lines += [
        "",
        f"One {longest:g} s run read through its solution callback: problems with an incumbent "
        f"by time t and the mean gap of those incumbents to the run's final bound.",
        "",
        "| preset | t (s) | with incumbent | gap to final bound % |",
        "|---|---|---|---|",
    ]
    for preset, by_limit in runs.items():
        for t, have, gap in curve(by_limit[longest], limits):
            lines.append(f"| {preset} | {t:g} | {have} | {fmt(gap)} |")
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
