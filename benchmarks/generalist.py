"""The generalist ``hybridnet`` checkpoint against issue 14's targets for the policy alone.

    OMP_NUM_THREADS=1 nice python benchmarks/generalist.py [--small 200] [--medium 200]
        [--large 200] [--xl 20] [--xxl 5] [--rounds 4] [--samples 16] [--quick]
        [--out benchmarks/results]

Per scale, through :func:`hybridnet_rl.evaluation.run_method`: the generalist at best of K,
its phases before the assignment features (:data:`PHASE_3`) and before the dynamic
features (:data:`PHASE_2`), its start before the self-imitation
phase (:data:`START`, what self-imitation added), the shipped
paper-row checkpoint that did best there before it (:data:`BEFORE`), EDF, the GA
and CP-SAT (:data:`CPSAT_LIMITS`; none on large, where 200 problems at 20 s take the paper
tables' hour: their CP-SAT row is the reference there). Sets as in
``benchmarks/search_ablation.py``: ``paper:small`` and ``paper:medium`` and the generated large
set (seed 0) under the reference semantics, the policies over ``--rounds`` rounds (human
learning), the deterministic methods one (identical rounds under the reference rule); the
``xl`` and ``xxl`` presets, seed 0, exact semantics, one round. Writes ``generalist.md``.

The generalist was trained and selected on generated problems only (its recipes:
``hybridnet_rl/configs/experiment/hybridnet*.yaml``); the paper's test sets only measure.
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
from search_ablation import add_set_arguments, problem_sets

from hybridnet_rl.envs import RunSettings
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.spec import problem_batch

GENERALIST = "hybridnet"
#: The generalist's third phase, from which the assignment-features phase started (ablation).
PHASE_3 = "hybridnet-dynamic"
#: The generalist's second phase, from which the dynamic-features phase started (ablation).
PHASE_2 = "hybridnet-mix"
#: The checkpoint the generalist's self-imitation phase started from, for the ablation.
START = "hybridnet-medium-greedy-rollout"
#: The best shipped paper-row checkpoint per scale before the generalist (issue 14's table).
BEFORE = {
    "small": "hybridnet-small",
    "medium": "hybridnet-medium",
    "large": "hybridnet-medium-greedy-rollout",
    "xl": "hybridnet-medium-greedy-rollout",
    "xxl": "hybridnet-medium-greedy-rollout",
}
#: CP-SAT seconds per problem per scale (``None``: no CP-SAT row; see the module docstring).
CPSAT_LIMITS = {"small": 1.0, "medium": 1.0, "large": None, "xl": 10.0, "xxl": 10.0}
#: Issue 14's targets of the policy alone: (feasibility % at least, adjusted makespan at most).
TARGETS = {"small": (87.5, 212.0), "medium": (76.5, 515.0), "large": (66.0, 1230.0)}
#: At XL: CP-SAT's feasible makespan may be beaten by at most this factor ...
XL_MAKESPAN_FACTOR = 1.05
#: ... in at least this many times less time per problem.
XL_SPEEDUP = 20.0
HEADER = (
    "| scale | row | feasible % | adjusted makespan | feasible makespan | gap to opt. % "
    "| CPU s | wall s |"
)


def rows(scale: str, samples: int) -> list[tuple[str, str, dict, bool]]:
    """(label, method, options, sampled) of the rows of ``scale``."""
    out = [
        (
            f"HybridNet generalist K={samples} ({GENERALIST})",
            "hybridnet",
            {"samples": samples, "checkpoint": GENERALIST},
            True,
        ),
        (
            f"without assignment features, K={samples} ({PHASE_3})",
            "hybridnet",
            {"samples": samples, "checkpoint": PHASE_3},
            True,
        ),
        (
            f"without dynamic features, K={samples} ({PHASE_2})",
            "hybridnet",
            {"samples": samples, "checkpoint": PHASE_2},
            True,
        ),
    ]
    if BEFORE[scale] != START:
        out.append(
            (
                f"self-imitation start, K={samples} ({START})",
                "hybridnet",
                {"samples": samples, "checkpoint": START},
                True,
            )
        )
    out += [
        (
            f"HybridNet before, K={samples} ({BEFORE[scale]})",
            "hybridnet",
            {"samples": samples, "checkpoint": BEFORE[scale]},
            True,
        ),
        ("EDF", "edf", {}, False),
        ("GA", "genetic", {}, False),
    ]
    limit = CPSAT_LIMITS[scale]
    if limit is not None:
        out.append((f"CP-SAT {limit:g} s", "cpsat", {"time_limit": limit}, False))
    return out


def target_lines(results: dict, samples: int) -> list[str]:
    """Each target of the policy alone against what this run measured."""
    mine = f"HybridNet generalist K={samples} ({GENERALIST})"
    out = ["Targets of the policy alone (issue 14):", ""]
    for scale, (feasible, makespan) in TARGETS.items():
        if (scale, mine) not in results:
            continue
        s = results[(scale, mine)]
        ga = results[(scale, "GA")]
        met = s["feasibility_pct"] >= feasible and s["adjusted_makespan"] <= makespan
        # beaten: at least as feasible and a lower adjusted makespan (which counts infeasibility)
        beats_ga = (
            s["feasibility_pct"] >= ga["feasibility_pct"]
            and s["adjusted_makespan"] < ga["adjusted_makespan"]
        )
        out.append(
            f"- {scale}: {s['feasibility_pct']:.2f} % / {s['adjusted_makespan']:.2f} against "
            f">= {feasible:g} % / <= {makespan:g}: {'met' if met else 'missed'}"
            + (
                ""
                if scale == "large"
                else f"; GA {ga['feasibility_pct']:.2f} % / "
                f"{ga['adjusted_makespan']:.2f}: {'beaten' if beats_ga else 'not beaten'}"
            )
        )
    cpsat = f"CP-SAT {CPSAT_LIMITS['xl']:g} s"
    if ("xl", mine) in results and ("xl", cpsat) in results:
        s, c = results[("xl", mine)], results[("xl", cpsat)]
        speedup = c["runtime_per_problem_s"] / max(s["runtime_per_problem_s"], 1e-9)
        feasible = s["feasibility_pct"] >= c["feasibility_pct"]
        close = s["feasible_makespan"] <= XL_MAKESPAN_FACTOR * c["feasible_makespan"]
        out.append(
            f"- xl: feasible {s['feasibility_pct']:.2f} % against {cpsat}'s "
            f"{c['feasibility_pct']:.2f} % ({'as feasible' if feasible else 'less feasible'}); "
            f"feasible makespan {s['feasible_makespan']:.2f} against {c['feasible_makespan']:.2f} "
            f"({'within' if close else 'not within'} {XL_MAKESPAN_FACTOR - 1:.0%}); "
            f"{speedup:.1f} x less time per problem (target {XL_SPEEDUP:g} x): "
            + ("met" if feasible and close and speedup >= XL_SPEEDUP else "missed")
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_set_arguments(parser, (200, 200, 200, 20))
    parser.add_argument("--xxl", type=int, default=5, help="problems (0: none)")
    add_output_arguments(parser, "3 problems per scale, 1 round, into runs/")
    args = parser.parse_args(argv)
    if args.quick:
        args.small = args.medium = args.large = args.xl = 3
        args.xxl, args.rounds = 1, 1
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")
    tic = time.time()
    sets = {s: (b, st, r, d) for s, (b, st, r, _, d) in problem_sets(args).items()}
    if args.xxl:
        specs = get_generator("xxl", seed=0).sample(args.xxl)
        exact = RunSettings(semantics="exact", rounds=1, seed=0)
        sets["xxl"] = (problem_batch(specs), exact, 1, f"xxl preset, seed 0, {args.xxl}")
    lines = [HEADER, "|" + "---|" * 8]
    results, sources = {}, []
    for scale, (batch, settings, rounds, desc) in sets.items():
        sources.append(f"{scale}: {desc}, {settings.semantics} semantics")
        scale_rows = rows(scale, args.samples)
        runs = run_rows(batch, settings, rounds, scale_rows)
        last = scale_rows[-1][0]
        optimum = runs[last][0].optimum() if last.startswith("CP-SAT") else None
        add_summaries(lines, results, scale, runs, optimum)
    lines += ["", *target_lines(results, args.samples)]
    intro = [
        "# The generalist checkpoint against its targets (policy alone)",
        "",
        command_line("generalist.py", argv)
        + wall_note(tic)
        + "; ".join(sources)
        + f". Policies run {args.rounds} rounds per "
        "problem (best of K chosen on estimated durations each round; the result depends on "
        "the sampling seed 0), the others 1. Gap to opt.: against the CP-SAT row where it "
        "proved the optimum (small, medium). CPU s: process CPU seconds per problem and round; "
        "wall s: the method's own time per problem. Large has no CP-SAT row: the paper tables' "
        "20 s CP-SAT on the same 200 problems is its reference (68.50 % / 1127.80).",
        "",
    ]
    write_results(args, intro + lines, "generalist.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
