"""``hybridnet-rl demo``: generate problems, solve them with every method, table + Gantt chart.

Runs HybridNet with the shipped generalist checkpoint ``hybridnet`` (any scale and team), or the
one ``--checkpoint`` names. The Gantt chart shows the first problem the first method scheduled
feasibly, or says in its title that none was.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.output import check_out_folder
from hybridnet_rl.commands.problems import add_team_arguments, generated_problems
from hybridnet_rl.commands.runs import add_run_arguments, run_settings
from hybridnet_rl.errors import UserError
from hybridnet_rl.fileio import write_text
from hybridnet_rl.names import PRESETS

BASELINES = ["edf", "genetic"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scale", choices=list(PRESETS), default="small", help="generator preset (default small)"
    )
    parser.add_argument("--count", type=int, default=20, help="problems to generate (default 20)")
    add_team_arguments(parser)
    add_run_arguments(parser, rounds=1, time_limit=10.0)
    parser.add_argument(
        "--out", type=Path, default=Path("demo"), help="output folder (default demo)"
    )


def run(args: argparse.Namespace) -> int:
    from hybridnet_rl.checkpoints import METHOD_CHECKPOINTS, default_checkpoint
    from hybridnet_rl.commands.benchmark import build_methods, solve_all, summarize
    from hybridnet_rl.paper.report import markdown_table
    from hybridnet_rl.problem.gantt import draw_gantt

    if args.count < 1:
        raise UserError("--count must be at least 1")
    check_out_folder(args.out)
    settings = run_settings(args)
    checkpoint = args.checkpoint or default_checkpoint("hybridnet")
    methods = list(BASELINES)
    if checkpoint is not None:
        methods.insert(0, "hybridnet")
    else:
        name = METHOD_CHECKPOINTS["hybridnet"]
        print(f"note: no shipped checkpoint {name}.pt; running the baselines only")
    problems, names, source = generated_problems(args, args.scale, args.count, args.seed)
    built = build_methods(methods, args, settings, checkpoint=checkpoint)
    results = solve_all(built, problems, args, settings)
    table = markdown_table(summarize(results, ceiling=True))
    print(f"\n{source}, {settings.rounds} round(s)\n")
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "table.md", table + "\n")
    shown = methods[0]
    last = settings.rounds - 1
    feasible = results[shown].feasible[:, last].nonzero().flatten().tolist()
    index = feasible[0] if feasible else 0
    verdict = "" if feasible else f" (no problem was feasible for {shown})"
    gantt = args.out / "gantt.png"
    draw_gantt(
        problems,
        index,
        results[shown].action[index, last],
        results[shown].round_result(last),
        path=gantt,
        title=f"{names[index]}: {shown}, round {last + 1}{verdict}",
    )
    print(f"\nwrote {args.out / 'table.md'} and {gantt} ({names[index]}, {shown})")
    return 0
