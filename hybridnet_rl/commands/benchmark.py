"""``hybridnet-rl benchmark``: several methods on one problem set, a table and a plot.

CP-SAT runs too (unless ``--no-ceiling``), so every row has the gap to the optimum and the
feasibility ceiling beside it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.cli import UserError
from hybridnet_rl.commands.common import (
    add_problem_arguments,
    add_run_arguments,
    load_problems,
    make_method,
    run_from_args,
    run_settings,
    write_json,
)
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import RunResult
from hybridnet_rl.report import markdown_table, plot_summary

CEILING_METHOD = "cpsat"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--methods", help="comma-separated method names, e.g. edf,genetic,cpsat")
    parser.add_argument(
        "--preset", choices=["paper"], default=None, help="reproduce the paper's tables instead"
    )
    parser.add_argument("--quick", action="store_true", help="with --preset: a few problems")
    add_problem_arguments(parser, required=False)
    add_run_arguments(parser)
    parser.add_argument("--no-ceiling", action="store_true", help="do not run CP-SAT")
    parser.add_argument("--out", type=Path, required=True, help="output folder")


def run_benchmark(
    args: argparse.Namespace, methods: list[str], settings: RunSettings
) -> dict[str, RunResult]:
    problems, names = load_problems(args)
    results: dict[str, RunResult] = {}
    ordered = list(dict.fromkeys(methods + ([] if args.no_ceiling else [CEILING_METHOD])))
    for name in ordered:
        method = make_method(name, args, settings, warn_ignored=False)
        results[name] = run_from_args(method, problems, settings, args, name)
    args._names, args._problems = names, problems
    return results


def run(args: argparse.Namespace) -> int:
    if args.preset == "paper":
        from hybridnet_rl.paper import reproduce

        return reproduce(quick=args.quick, out=args.out)
    if not args.methods:
        raise UserError("--methods is required (or --preset paper)")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    settings = run_settings(args)
    results = run_benchmark(args, methods, settings)
    optimum = None if args.no_ceiling else results[CEILING_METHOD].optimum()
    summaries = {name: r.summary(optimum) for name, r in results.items()}
    table = markdown_table(summaries)
    source = args._source
    header = (
        f"Benchmark on {source} ({len(args._names)} problems x {settings.rounds} rounds, "
        f"{settings.semantics} semantics{', stochastic humans' if settings.stochastic else ''})"
    )
    gave_up = [note for r in results.values() if (note := r.gave_up_note())]
    if gave_up:
        header += f"\n\n{'; '.join(gave_up)}: counted infeasible."
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.md").write_text(f"{header}\n\n{table}\n")
    ceiling = None
    optimum_makespan = None
    if optimum is not None:
        ceiling = summaries[CEILING_METHOD].get("feasibility_pct")
        optimum_makespan = summaries[CEILING_METHOD].get("adjusted_makespan")
    plot_summary(summaries, args.out / "plot.png", ceiling, optimum_makespan, title=header)
    write_json(
        args.out / "results.json",
        {
            "summaries": summaries,
            "problems": {name: r.records(args._names) for name, r in results.items()},
        },
    )
    print(f"{header}\n\n{table}\n\nwrote {args.out}/table.md, plot.png, results.json")
    return 0
