"""``hybridnet-rl benchmark``: several methods on one problem set, a table and a plot.

CP-SAT runs too (unless ``--no-ceiling``), so every row has the gap to the optimum and the
feasibility ceiling beside it.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from hybridnet_rl.commands.output import check_out_folder, write_json
from hybridnet_rl.commands.problems import add_problem_arguments, load_problems
from hybridnet_rl.commands.runs import (
    add_run_arguments,
    check_methods,
    make_method,
    run_from_args,
    run_settings,
)
from hybridnet_rl.constants import QUICK_OUT_DIR
from hybridnet_rl.distributed_ray import add_ray_argument
from hybridnet_rl.errors import UserError
from hybridnet_rl.fileio import write_text
from hybridnet_rl.names import METHODS

if TYPE_CHECKING:
    from tensordict import TensorDict

    from hybridnet_rl.envs import RunSettings
    from hybridnet_rl.evaluation import Method, RunResult

CEILING_METHOD = "cpsat"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--methods",
        help=f"comma-separated methods, e.g. edf,genetic,cpsat; of {{{','.join(METHODS)}}}",
    )
    parser.add_argument(
        "--paper",
        action="store_true",
        help="reproduce the paper's Tables I-III and the learning benchmark instead",
    )
    # the older spelling of --paper (a preset elsewhere names a generator)
    parser.add_argument("--preset", choices=["paper"], default=None, help=argparse.SUPPRESS)
    parser.add_argument(
        "--quick", action="store_true", help=f"with --paper: a few problems, into {QUICK_OUT_DIR}"
    )
    add_problem_arguments(parser, required=False)
    add_run_arguments(parser)
    add_ray_argument(parser, chunk_size=True)
    parser.add_argument("--no-ceiling", action="store_true", help="do not run CP-SAT")
    parser.add_argument(
        "--anytime",
        action="store_true",
        help="quality against time per problem, one round: CP-SAT up to --time-limit (default "
        "60 s), GA by generations, EDF, policies (POLICY:CHECKPOINT in --methods) greedy and at "
        "K = 1, 2, 4 .. --samples; writes anytime.md, anytime.png, anytime.json",
    )
    parser.add_argument("--out", type=Path, default=None, help="output folder")


def build_methods(
    methods: list[str],
    args: argparse.Namespace,
    settings: RunSettings,
    ceiling: bool = True,
    checkpoint: str | None = None,
) -> dict[str, Method]:
    """Every method (and CP-SAT, for the optimum, if ``ceiling``), built but not run yet."""
    ordered = list(dict.fromkeys(methods + ([CEILING_METHOD] if ceiling else [])))
    return {
        name: make_method(name, args, settings, warn_ignored=False, checkpoint=checkpoint)
        for name in ordered
    }


def solve_all(
    methods: dict[str, Method],
    problems: TensorDict,
    args: argparse.Namespace,
    settings: RunSettings,
) -> dict[str, RunResult]:
    """Run each of :func:`build_methods`' methods on ``problems``."""
    return {
        name: run_from_args(method, problems, settings, args, name)
        for name, method in methods.items()
    }


def summarize(results: dict[str, RunResult], ceiling: bool) -> dict[str, dict[str, float]]:
    """Each method's metrics, with gaps to CP-SAT's optimum when it ran."""
    optimum = results[CEILING_METHOD].optimum() if ceiling else None
    return {name: r.summary(optimum) for name, r in results.items()}


def run(args: argparse.Namespace) -> int:
    if args.ray is not None and (args.paper or args.preset or args.anytime):
        raise UserError("--ray: not with --paper or --anytime (they run here)")
    if args.paper or args.preset == "paper":
        from hybridnet_rl.paper import reproduce

        out = args.out or (Path(QUICK_OUT_DIR) if args.quick else None)
        if out is None:
            raise UserError("--out is required (the folder of the tables)")
        check_out_folder(out)
        return reproduce(quick=args.quick, out=out)
    if args.out is None:
        raise UserError("--out is required (the folder of table.md, plot.png, results.json)")
    check_out_folder(args.out)
    if args.anytime:
        return run_anytime(args)
    if not args.methods:
        raise UserError("--methods is required (or --paper)")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods:
        raise UserError(f"--methods {args.methods!r}: names no method")
    from hybridnet_rl.paper.report import markdown_table, plot_summary

    settings = run_settings(args)
    check_methods(methods)  # before any problem is made or solved
    problems, names, source = load_problems(args)
    built = build_methods(methods, args, settings, ceiling=not args.no_ceiling)
    results = solve_all(built, problems, args, settings)
    summaries = summarize(results, ceiling=not args.no_ceiling)
    table = markdown_table(summaries)
    header = (
        f"Benchmark on {source} ({len(names)} problems x {settings.rounds} rounds, "
        f"{settings.semantics} semantics{', stochastic humans' if settings.stochastic else ''})"
    )
    gave_up = [note for r in results.values() if (note := r.gave_up_note())]
    if gave_up:
        header += f"\n\n{'; '.join(gave_up)}: counted infeasible."
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "table.md", f"{header}\n\n{table}\n")
    ceiling = optimum_makespan = None
    if not args.no_ceiling:
        ceiling = summaries[CEILING_METHOD].get("feasibility_pct")
        optimum_makespan = summaries[CEILING_METHOD].get("adjusted_makespan")
    plot_summary(summaries, args.out / "plot.png", ceiling, optimum_makespan, title=header)
    write_json(
        args.out / "results.json",
        {
            "summaries": summaries,
            "problems": {name: r.records(names) for name, r in results.items()},
        },
    )
    print(f"{header}\n\n{table}\n\nwrote {args.out}/table.md, plot.png, results.json")
    return 0


def run_anytime(args: argparse.Namespace) -> int:
    """``--anytime``: one problem set, every method at a ladder of effort settings."""
    from hybridnet_rl.anytime import MethodSpec, anytime_points, markdown, plot
    from hybridnet_rl.checkpoints import resolve_checkpoint
    from hybridnet_rl.policies import POLICIES

    settings = run_settings(args)
    specs = [MethodSpec.parse(m.strip()) for m in (args.methods or "edf,genetic").split(",")]
    for spec in specs:  # bad names fail here, in one line, before any work
        if spec.name not in POLICIES:
            make_method(spec.name, args, settings, warn_ignored=False)
            continue
        spec.checkpoint = spec.checkpoint or args.checkpoint
        if spec.checkpoint is None:
            raise UserError(f"--methods {spec.name}: give its checkpoint, {spec.name}:NAME_OR_PATH")
        resolve_checkpoint(spec.checkpoint)
    problems, names, source = load_problems(args)
    points = anytime_points(
        problems,
        specs,
        max_time_limit=args.time_limit or 60.0,
        max_samples=args.samples,
        settings=settings,
        progress=not args.no_progress,
    )
    title = f"{source}: {len(names)} problems, 1 round, {settings.semantics} semantics"
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "anytime.md", markdown(points, title) + "\n")
    plot(points, args.out / "anytime.png", title)
    write_json(args.out / "anytime.json", {"title": title, "points": [vars(p) for p in points]})
    print(f"{markdown(points, title)}\n\nwrote {args.out}/anytime.md, anytime.png, anytime.json")
    return 0
