"""``hybridnet-rl solve``: run one method on a problem set and write results JSON.

Under reference semantics with deterministic humans every round is the same problem (the
reference never lets humans learn), so ``--rounds`` defaults to 1 there instead of 4.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.output import check_out_file, write_json
from hybridnet_rl.commands.problems import add_problem_arguments, load_problems
from hybridnet_rl.commands.runs import (
    add_method_argument,
    add_run_arguments,
    check_methods,
    identical_rounds,
    make_method,
    run_from_args,
    run_settings,
)
from hybridnet_rl.distributed_ray import add_ray_argument


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_method_argument(parser)
    add_problem_arguments(parser)
    add_run_arguments(parser)
    add_ray_argument(parser, chunk_size=True)
    parser.add_argument("--out", type=Path, required=True, help="results JSON file")


def run(args: argparse.Namespace) -> int:
    from hybridnet_rl.solvers.cpsat_rounds import plan_records, plan_summary

    check_out_file(args.out)
    settings = run_settings(args)
    check_methods([args.method])
    problems, names, _ = load_problems(args)
    method = make_method(args.method, args, settings)
    if args.rounds is None and identical_rounds(args):
        print(
            "note: reference semantics with deterministic humans: every round is the same "
            "problem, so 1 round is solved (--rounds R repeats it, e.g. to average a policy's "
            "sampling)"
        )
    result = run_from_args(method, problems, settings, args, args.method)
    summary = result.summary()
    # --ray is left out: where the problems ran changes no result; --chunk-size, --horizon (only
    # the learning-aware planners read it) and --max-memory (a refusal threshold) where not given
    unused = ("overrides", "command", "ray")
    optional = ("chunk_size", "horizon", "max_memory")
    unused += tuple(key for key in optional if getattr(args, key) is None)
    recorded = {
        key: (str(v) if isinstance(v, Path) else v)
        for key, v in vars(args).items()
        if not key.startswith("_") and key not in unused
    }
    recorded["rounds"] = settings.rounds
    payload = {
        "method": args.method,
        "settings": recorded,
        "summary": summary,
        "problems": result.records(names),
    }
    plans = getattr(method, "plan_log", None)
    if plans is not None:  # learning-aware CP-SAT: its joint plans, proven bounds included
        payload["plans"] = plan_records(plans, names)
        payload["summary"].update(plan_summary(payload["plans"]))
    write_json(args.out, payload)
    gave_up = result.gave_up_note()
    print(
        f"{args.method}: feasibility {summary['feasibility_pct']:.2f} %, adjusted makespan "
        f"{summary['adjusted_makespan']:.2f} over {summary['executions']} runs"
        + (f"; {gave_up}, counted infeasible" if gave_up else "")
        + f" -> {args.out}"
    )
    return 0
