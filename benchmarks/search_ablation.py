"""What each search technique adds to the policy, at each scale, and the CPU time it costs.

    OMP_NUM_THREADS=1 nice python benchmarks/search_ablation.py [--small 50] [--medium 50]
        [--large 20] [--xl 10] [--rounds 4] [--time-limit 1] [--samples 16] [--quick]
        [--out benchmarks/results]

Rows per scale, every one through :func:`hybridnet_rl.evaluation.run_method` (one evaluation
path): the policy alone (best of K), ``hybridnet-search`` without CP-SAT (policy samples and
EDF, then local search for the whole budget), ``hybridnet-search`` (then CP-SAT hinted with the
best schedule), and beside them EDF, the GA and plain CP-SAT at 1 s and 10 s per problem.

Sets: the first problems of ``paper:small`` and ``paper:medium`` and of the generated large set
(seed 0, as the paper tables draw it), reference semantics as in the paper tables: ``--rounds``
rounds for the sampled rows (policy and search; rounds are identical problems under the
reference rule, so they average the sampling), one for the deterministic rows; and the ``xl``
preset, seed 0, exact semantics, one round. Policy checkpoint: ``hybridnet-search``'s default
(the generalist ``hybridnet`` where it is shipped) on every scale. Writes ``search_ablation.md``.

Times: *CPU s* is process CPU time per problem and round (one torch thread), *wall s* the
method's own per-problem time. Budgets are wall-clock, so on a loaded machine the search does
less within them; the load average is printed with the table.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import torch
from _tables import (
    add_output_arguments,
    add_summaries,
    command_line,
    run_rows,
    wall_note,
    write_results,
)

from hybridnet_rl.checkpoints import default_checkpoint
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.paper.published import KNOWN_OPTIMUM
from hybridnet_rl.paper.settings import PAPER_SETTINGS, PaperSettings
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.spec import problem_batch

#: The issue's targets for hybridnet-search within 1 s per problem (adjusted makespan).
TARGETS = {"small": 208.0, "medium": 500.0}
#: CP-SAT's optimal adjusted makespan on the whole sets (the one table of published optima).
WHOLE_SET_OPTIMUM = {scale: optimum for scale, (_, optimum) in KNOWN_OPTIMUM.items()}
HEADER = (
    "| scale | row | feasible % | adjusted makespan | feasible makespan | gap to opt. % "
    "| CPU s | wall s | note |"
)


def add_set_arguments(parser: argparse.ArgumentParser, counts: tuple[int, ...]) -> None:
    """``--small --medium --large --xl`` problem counts (0: skip the scale), ``--rounds`` of
    the sampled rows and ``--samples`` K, as :func:`problem_sets` reads them."""
    for scale, count in zip(("small", "medium", "large", "xl"), counts, strict=True):
        parser.add_argument(f"--{scale}", type=int, default=count, help="problems (0: none)")
    parser.add_argument("--rounds", type=int, default=4, help="rounds of the sampled rows")
    parser.add_argument("--samples", type=int, default=16)


def problem_sets(args) -> dict[str, tuple]:
    """scale -> (problem batch, run settings, sampled rounds, checkpoint, description)."""
    ref = PAPER_SETTINGS.replace(seed=0)
    exact = RunSettings(semantics="exact", rounds=1, seed=0)
    sets = {}
    if args.small:
        batch = problem_batch(load_data("paper:small", limit=args.small))
        sets["small"] = (batch, ref, args.rounds, None, f"paper:small[:{args.small}]")
    if args.medium:
        batch = problem_batch(load_data("paper:medium", limit=args.medium))
        sets["medium"] = (batch, ref, args.rounds, None, f"paper:medium[:{args.medium}]")
    if args.large:
        large = PaperSettings()
        specs = get_generator("large", seed=large.large_seed).sample(large.large_count)
        desc = f"generated large, seed {large.large_seed}, [:{args.large}]"
        sets["large"] = (problem_batch(specs[: args.large]), ref, args.rounds, None, desc)
    if args.xl:
        specs = get_generator("xl", seed=0).sample(args.xl)
        sets["xl"] = (problem_batch(specs), exact, 1, None, f"xl preset, seed 0, {args.xl}")
    return sets


def rows(args, checkpoint: str | None) -> list[tuple[str, str, dict, bool]]:
    """(label, method, options, sampled) of every row."""
    ck = checkpoint or default_checkpoint("hybridnet-search")
    search = {"samples": args.samples, "checkpoint": ck, "time_limit": args.time_limit}
    return [
        (
            f"HybridNet K={args.samples} ({ck})",
            "hybridnet",
            {"samples": args.samples, "checkpoint": ck},
            True,
        ),
        (
            f"+ EDF start + local search, {args.time_limit:g} s",
            "hybridnet-search",
            {**search, "cpsat": False},
            True,
        ),
        (
            f"+ CP-SAT hint = hybridnet-search, {args.time_limit:g} s",
            "hybridnet-search",
            search,
            True,
        ),
        ("EDF", "edf", {}, False),
        ("GA", "genetic", {}, False),
        ("CP-SAT 1 s", "cpsat", {"time_limit": 1.0}, False),
        (f"CP-SAT {args.long_limit:g} s", "cpsat", {"time_limit": args.long_limit}, False),
    ]


def _note(method) -> str:
    stats = getattr(method, "stats", None)
    if not stats:
        return ""
    total = {k: sum(s.get(k, 0) for s in stats) for k in stats[0]}
    calls = len(stats)
    parts = []
    if "schedules_per_s" in total:
        parts.append(
            f"local search {total['schedules_per_s'] / calls:,.0f} schedules/s, "
            f"{total['iterations'] / calls:.0f} it."
        )
    sources = [k[5:] for k in total if k.startswith("from ")]
    parts.append(
        "best from "
        + ", ".join(f"{s} {int(total['from ' + s])}" for s in sources if total["from " + s])
    )
    return "; ".join(parts)


def target_lines(results: dict, args) -> list[str]:
    """The issue's targets for the search row, against what this run measured.

    The small and medium targets are on the whole sets, whose optimal adjusted makespans are
    206.05 and 489.73 (:data:`WHOLE_SET_OPTIMUM`); on a subset the target is read as the same
    ratio to the subset's optimum (the longest CP-SAT row, optimal on every problem there).
    """
    search = f"+ CP-SAT hint = hybridnet-search, {args.time_limit:g} s"
    cpsat = f"CP-SAT {args.long_limit:g} s"
    out = [f"Targets (hybridnet-search within {args.time_limit:g} s per problem):", ""]
    for scale, target in TARGETS.items():
        if (scale, search) not in results:
            continue
        mine = results[(scale, search)]["adjusted_makespan"]
        best = results[(scale, cpsat)]["adjusted_makespan"]
        allowed = target / WHOLE_SET_OPTIMUM[scale]
        out.append(
            f"- {scale}: adjusted makespan {mine:.2f}, {mine / best:.4f} x the subset's {cpsat} "
            f"({best:.2f}); the target {target:g} is {allowed:.4f} x the whole set's optimum "
            f"{WHOLE_SET_OPTIMUM[scale]:g}: " + ("met" if mine / best <= allowed else "missed")
        )
    if ("xl", search) in results:
        mine, best = results[("xl", search)], results[("xl", cpsat)]
        key = ("feasibility_pct", "adjusted_makespan", "feasible_makespan")
        better = (mine[key[0]], -mine[key[1]]) > (best[key[0]], -best[key[1]])
        out.append(
            "- xl: feasible %, adjusted and feasible makespan "
            + ", ".join(f"{mine[k]:.2f}" for k in key)
            + f" against {cpsat}'s "
            + ", ".join(f"{best[k]:.2f}" for k in key)
            + ": "
            + ("better" if better else "not better")
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_set_arguments(parser, (50, 50, 20, 10))
    parser.add_argument("--time-limit", type=float, default=1.0, help="search s per problem")
    parser.add_argument("--long-limit", type=float, default=10.0, help="the longer CP-SAT row")
    add_output_arguments(parser, "3 problems per scale, 1 round, CP-SAT 2 s, into runs/")
    args = parser.parse_args(argv)
    if args.quick:
        args.small = args.medium = args.large = args.xl = 3
        args.rounds, args.long_limit = 1, 2.0
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")
    tic = time.time()
    lines = [HEADER, "|" + "---|" * 9]
    results = {}
    sources = []
    for scale, (batch, settings, rounds, checkpoint, desc) in problem_sets(args).items():
        sources.append(f"{scale}: {desc}, {settings.semantics} semantics")
        scale_rows = rows(args, checkpoint)
        runs = run_rows(batch, settings, rounds, scale_rows)
        optimum = runs[scale_rows[-1][0]][0].optimum()
        add_summaries(lines, results, scale, runs, optimum, note=_note)
    lines += ["", *target_lines(results, args)]
    intro = [
        "# Search ablation: what each technique adds to the policy",
        "",
        command_line("search_ablation.py", argv)
        + wall_note(tic)
        + "; ".join(sources)
        + ". Sampled rows (policy, search) run "
        f"{args.rounds} rounds, the others 1 (identical rounds under the reference rule). "
        "Gap to opt.: against the optimum where the longest CP-SAT row proved it. CPU s: "
        "process CPU seconds per problem and round; wall s: the method's own time per problem.",
        "",
    ]
    write_results(args, intro + lines, "search_ablation.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
