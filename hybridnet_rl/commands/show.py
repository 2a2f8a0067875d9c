"""``hybridnet-rl show``: draw the Gantt chart of one problem's schedule by one method."""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.output import check_image_path
from hybridnet_rl.commands.runs import (
    add_method_argument,
    add_run_arguments,
    make_method,
    run_from_args,
    run_settings,
)
from hybridnet_rl.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "problem",
        help="one problem: paper:small/problem_0001 (bundled) or a problem_NNNN.txt header file",
    )
    add_method_argument(parser, default="cpsat")
    add_run_arguments(parser, rounds=1)
    parser.add_argument(
        "--round", type=int, default=None, help="round to draw, 1..--rounds (default: the last)"
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="image file; its extension picks the format (.png)"
    )


def run(args: argparse.Namespace) -> int:
    from hybridnet_rl.problem.gantt import draw_gantt
    from hybridnet_rl.problem.io import load_data
    from hybridnet_rl.problem.spec import problem_batch

    check_image_path(args.out)
    settings = run_settings(args)
    # rounds are numbered from 1 on the command line and in titles, as demo prints them
    shown = settings.rounds if args.round is None else args.round
    if not 1 <= shown <= settings.rounds:
        raise UserError(f"--round must be in 1..{settings.rounds}")
    r = shown - 1
    specs = load_data(args.problem)
    if len(specs) != 1:
        raise UserError(
            f"{args.problem}: names {len(specs)} problems; show draws one "
            "(e.g. paper:small/problem_0001)"
        )
    spec = specs[0]
    problems = problem_batch([spec])
    method = make_method(args.method, args, settings)
    result = run_from_args(method, problems, settings, args, args.method, progress=False)
    title = f"{spec.name}: {args.method}, round {shown} ({settings.semantics} semantics)"
    draw_gantt(problems, 0, result.action[0, r], result.round_result(r), path=args.out, title=title)
    print(f"wrote {args.out}")
    return 0
