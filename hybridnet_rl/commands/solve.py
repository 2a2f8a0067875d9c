"""``hybridnet-rl solve``: run one method on a problem set and write results JSON."""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.common import (
    add_problem_arguments,
    add_run_arguments,
    load_problems,
    make_method,
    run_from_args,
    run_settings,
    write_json,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--method", required=True, help="solver or policy name")
    add_problem_arguments(parser)
    add_run_arguments(parser)
    parser.add_argument("--out", type=Path, required=True, help="results JSON file")


def run(args: argparse.Namespace) -> int:
    problems, names = load_problems(args)
    settings = run_settings(args)
    method = make_method(args.method, args, settings)
    result = run_from_args(method, problems, settings, args, args.method)
    summary = result.summary()
    payload = {
        "method": args.method,
        "settings": {
            key: (str(v) if isinstance(v, Path) else v)
            for key, v in vars(args).items()
            if not key.startswith("_") and key not in ("overrides", "command")
        },
        "summary": summary,
        "problems": result.records(names),
    }
    write_json(args.out, payload)
    gave_up = result.gave_up_note()
    print(
        f"{args.method}: feasibility {summary['feasibility_pct']:.2f} %, adjusted makespan "
        f"{summary['adjusted_makespan']:.2f} over {summary['executions']} runs"
        + (f"; {gave_up}, counted infeasible" if gave_up else "")
        + f" -> {args.out}"
    )
    return 0
