"""``hybridnet-rl solve``: run one method on a problem set and write results JSON."""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.common import (
    add_problem_arguments,
    add_run_arguments,
    load_problems,
    make_method,
    write_json,
)
from hybridnet_rl.evaluation import run_method


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--method", required=True, help="solver or policy name")
    add_problem_arguments(parser)
    add_run_arguments(parser)
    parser.add_argument("--out", type=Path, required=True, help="results JSON file")


def run(args: argparse.Namespace) -> int:
    problems, names = load_problems(args)
    method = make_method(args.method, args)
    result = run_method(
        method,
        problems,
        name=args.method,
        rounds=args.rounds,
        semantics=args.semantics,
        stochastic=args.stochastic,
        estimator_noise=args.estimator_noise,
        seed=args.seed,
        progress=not args.no_progress,
    )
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
    print(
        f"{args.method}: feasibility {summary['feasibility_pct']:.2f} %, adjusted makespan "
        f"{summary['adjusted_makespan']:.2f} over {summary['executions']} runs -> {args.out}"
    )
    return 0
