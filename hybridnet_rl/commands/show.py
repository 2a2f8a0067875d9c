"""``hybridnet-rl show``: draw the Gantt chart of one problem's schedule by one method."""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.common import (
    add_run_arguments,
    make_method,
    run_from_args,
    run_settings,
)
from hybridnet_rl.errors import UserError
from hybridnet_rl.gantt import draw_gantt
from hybridnet_rl.io import load_data
from hybridnet_rl.problem import problem_batch


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "problem",
        help="one problem: paper:small/problem_0001 (bundled) or a problem_NNNN.txt header file",
    )
    parser.add_argument("--method", default="cpsat", help="solver or policy name")
    add_run_arguments(parser)
    parser.set_defaults(rounds=1)
    parser.add_argument("--round", type=int, default=None, help="round to draw (default: last)")
    parser.add_argument("--out", type=Path, required=True, help="PNG file")


def run(args: argparse.Namespace) -> int:
    specs = load_data(args.problem)
    if len(specs) != 1:
        raise UserError(
            f"{args.problem}: names {len(specs)} problems; show draws one "
            "(e.g. paper:small/problem_0001)"
        )
    spec = specs[0]
    settings = run_settings(args)
    rounds = settings.rounds
    r = rounds - 1 if args.round is None else args.round
    if not 0 <= r < rounds:
        raise UserError(f"--round must be in 0..{rounds - 1}")
    problems = problem_batch([spec])
    method = make_method(args.method, args, settings)
    result = run_from_args(method, problems, settings, args, args.method, progress=False)
    title = f"{spec.name}: {args.method}, round {r} ({settings.semantics} semantics)"
    draw_gantt(problems, 0, result.action[0, r], result.round_result(r), path=args.out, title=title)
    print(f"wrote {args.out}")
    return 0
