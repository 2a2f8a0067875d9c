"""hybridnet-search's CP-SAT step: how much of its time goes to the neighbourhood search.

    OMP_NUM_THREADS=1 nice python benchmarks/cpsat_lns.py [--seed 7] [--time-limit 1]
        [--shares 0,0.5,0.8,1] [--counts small:40,medium:30,large:20,xl:30] [--quick]
        [--out DIR]

``hybridnet-search`` with ``lns_share`` = each of ``--shares`` (0: CP-SAT's complete search
alone, as before) on *generated* problems of every scale and XL (``get_generator(scale,
seed=--seed)``; the default seed 7 is neither the paper's test sets nor the seed-0 sets of the
tables): this is where the default ``lns_share`` was chosen. small, medium and large run under
the paper's reference semantics, XL under exact semantics, one round each. The budget is wall
clock, so the numbers depend on the machine's load. Writes ``cpsat_lns.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import torch
from _tables import add_output_arguments, add_row, command_line, wall_note, write_results

from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import build_method
from hybridnet_rl.paper.settings import PAPER_SETTINGS
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.spec import problem_batch

#: Problems per scale.
COUNTS: dict[str, int] = {"small": 40, "medium": 30, "large": 20, "xl": 30}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7, help="seed of the generated sets")
    parser.add_argument("--time-limit", type=float, default=1.0, help="s per problem")
    parser.add_argument("--shares", default="0,0.5,0.8,1", help="lns_share values")
    parser.add_argument(
        "--counts",
        default=",".join(f"{scale}:{count}" for scale, count in COUNTS.items()),
        help="SCALE:PROBLEMS,... (scales of small, medium, large, xl)",
    )
    add_output_arguments(parser, "3 problems per scale, shares 0 and 0.5")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")
    shares = [float(s) for s in args.shares.split(",")]
    counts = {}
    for item in args.counts.split(","):
        scale, _, count = item.partition(":")
        if scale not in COUNTS or not count.isdigit() or int(count) < 1:
            parser.error(f"--counts {args.counts!r}: wants SCALE:PROBLEMS, SCALE in {[*COUNTS]}")
        counts[scale] = int(count)
    if args.quick:
        counts = dict.fromkeys(COUNTS, 3)
        shares = [0.0, 0.5]
    tic = time.time()
    lines = [
        "| scale | lns_share | feasible % | adjusted makespan | feasible makespan | proven "
        "optimal | s / problem |",
        "|---|---|---|---|---|---|---|",
    ]
    for scale, count in counts.items():
        problems = problem_batch(get_generator(scale, seed=args.seed).sample(count))
        settings = PAPER_SETTINGS.replace(seed=0, rounds=1)
        if scale == "xl":
            settings = RunSettings(semantics="exact", rounds=1, seed=0)
        for share in shares:
            method = build_method(
                "hybridnet-search", settings, time_limit=args.time_limit, lns_share=share
            )
            s = run_method(method, problems, settings, progress=False).summary()
            add_row(
                lines,
                f"| {scale} | {share:g} | {s['feasibility_pct']:.2f} | "
                f"{s['adjusted_makespan']:.2f} | {s['feasible_makespan']:.2f} | "
                f"{s['optimal']} | {s['runtime_per_problem_s']:.3f} |",
            )
    intro = [
        "# hybridnet-search: the CP-SAT step's share for the neighbourhood search",
        "",
        command_line("cpsat_lns.py", argv)
        + wall_note(tic)
        + f"Generated problems, seed {args.seed}: "
        + ", ".join(f"{scale} {count}" for scale, count in counts.items())
        + f"; {args.time_limit:g} s per problem, the default policy (best of 16, seed 0).",
        "",
    ]
    write_results(args, intro + lines, "cpsat_lns.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
