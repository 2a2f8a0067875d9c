"""``hybridnet-rl demo``: generate problems, solve them with every method, table + Gantt chart.

Uses the shipped HybridNet checkpoint of the chosen scale when the package has one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.checkpoints import CHECKPOINT_DIR
from hybridnet_rl.commands.benchmark import CEILING_METHOD, run_benchmark
from hybridnet_rl.commands.common import add_run_arguments, add_team_arguments, run_settings
from hybridnet_rl.gantt import draw_gantt
from hybridnet_rl.generator import PRESETS
from hybridnet_rl.report import markdown_table

BASELINES = ["edf", "genetic"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scale", choices=list(PRESETS), default="small")
    parser.add_argument("--count", type=int, default=20, help="problems to generate")
    add_team_arguments(parser)
    add_run_arguments(parser)
    parser.set_defaults(rounds=1, time_limit=10.0)
    parser.add_argument("--out", type=Path, default=Path("demo"), help="output folder")


def run(args: argparse.Namespace) -> int:
    checkpoint = CHECKPOINT_DIR / f"hybridnet-{args.scale}.pt"
    methods = list(BASELINES)
    if checkpoint.is_file():
        methods.insert(0, "hybridnet")
        args.checkpoint = str(checkpoint)
    else:
        print(f"note: no shipped checkpoint {checkpoint.name}; running the baselines only")
    args.data, args.limit, args.no_ceiling = None, None, False
    args.generate = f"{args.scale}:{args.count}:{args.seed}"
    settings = run_settings(args)
    results = run_benchmark(args, methods, settings)
    optimum = results[CEILING_METHOD].optimum()
    summaries = {name: r.summary(optimum) for name, r in results.items()}
    print(f"\n{args._source}, {settings.rounds} round(s)\n")
    print(markdown_table(summaries))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.md").write_text(markdown_table(summaries) + "\n")
    shown = methods[0]
    gantt = args.out / "gantt.png"
    draw_gantt(
        args._problems,
        0,
        results[shown].action[0, 0],
        results[shown].round_result(0),
        path=gantt,
        title=f"{args._names[0]}: {shown}",
    )
    print(f"\nwrote {args.out / 'table.md'} and {gantt}")
    return 0
