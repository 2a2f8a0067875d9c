"""Scenario ranking of best-of-K under stochastic humans: how many draws, how wide.

    OMP_NUM_THREADS=1 nice python benchmarks/robust_ranking.py [--problems 200] [--repeats 3]
        [--checkpoint hybridnet-stochastic] [--samples 8] [--seed 11] [--quick] [--out DIR]

Table II's setting (stochastic human durations drawn on every execution, the noisy Learning
Curve Estimator, reference semantics, one round) on *generated* problems of each scale
(``get_generator(scale, seed=--seed)``; the default seed 11 is neither the paper's test sets
nor the seed-0 large set of the tables): this is where ``SCENARIO_SCALE`` and Table II's
scenario count were chosen. Rows: EDF, the policy's best of K ranked under the estimates
(``scenarios = 0``, the default), and ranked by feasibility over ``S`` draws of the estimator's
noise with its std times ``scale`` (:func:`hybridnet_rl.policies.decoding.best_of`). Each row
runs ``--repeats`` seeds (the executions' draws and the sampling); mean ± std over them. CPU s:
process CPU seconds per problem. Writes ``robust_ranking.md``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings

import torch
from _tables import add_output_arguments, add_row, command_line, wall_note, write_results

from hybridnet_rl.constants import SCALES
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import build_method
from hybridnet_rl.paper.experiments import STOCHASTIC_SETTINGS
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.spec import problem_batch

#: ``(scenarios, scale)`` of the policy rows; ``(0, None)`` ranks under the estimates.
CONFIGS: tuple[tuple[int, float | None], ...] = (
    (0, None),
    (8, 2.0),
    (32, 1.0),
    (32, 2.0),
    (32, 3.0),
)


def measure(name: str, problems, repeats: int, **options) -> tuple[list[dict], float]:
    """Summaries of ``repeats`` seeded runs, and CPU seconds per problem and run."""
    summaries, cpu = [], time.process_time()
    for seed in range(repeats):
        settings = STOCHASTIC_SETTINGS.replace(rounds=1, seed=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            method = build_method(name, settings, warn_ignored=False, **options)
        summaries.append(run_method(method, problems, settings, progress=False).summary())
    per_run = (time.process_time() - cpu) / (repeats * problems.batch_size[0])
    return summaries, per_run


def stat(summaries: list[dict], key: str) -> str:
    values = [s[key] for s in summaries]
    spread = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.fmean(values):.2f} ± {spread:.2f}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--checkpoint", default="hybridnet-stochastic")
    parser.add_argument("--samples", type=int, default=8, help="K (Table II's: 8)")
    parser.add_argument("--seed", type=int, default=11, help="seed of the generated sets")
    add_output_arguments(parser, "10 problems per scale, 2 repeats, 2 configurations")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.quick:
        args.problems, args.repeats = 10, 2
    configs = CONFIGS[::3] if args.quick else CONFIGS
    tic = time.time()
    title = "# Scenario ranking of best-of-K under stochastic humans"
    lines = [
        title,
        "",
        "| scale | row | feasible % | adjusted makespan | CPU s |",
        "|---|---|---|---|---|",
    ]
    for scale in SCALES:
        problems = problem_batch(get_generator(scale, seed=args.seed).sample(args.problems))
        rows = [("EDF", "edf", {})]
        for scenarios, scale_ in configs:
            label = f"{args.checkpoint} K={args.samples}"
            options = {"samples": args.samples, "checkpoint": args.checkpoint}
            if scenarios:
                label += f", {scenarios} scenarios x {scale_:g} std"
                options |= {"scenarios": scenarios, "scenario_scale": scale_}
            else:
                label += ", ranked under the estimates"
            rows.append((label, "hybridnet", options))
        for label, name, options in rows:
            summaries, cpu = measure(name, problems, args.repeats, **options)
            feasible, adjusted = (
                stat(summaries, "feasibility_pct"),
                stat(summaries, "adjusted_makespan"),
            )
            add_row(lines, f"| {scale} | {label} | {feasible} | {adjusted} | {cpu:.3f} |")
    lines[0] = f"{title}\n\n{command_line('robust_ranking.py', argv)}{wall_note(tic)}"
    lines.append(
        f"\n{args.problems} generated problems per scale (seed {args.seed}), {args.repeats} "
        "repeats (seeds 0..): mean ± std over the repeats. The numbers depend on the sampling "
        "and the draws' seeds."
    )
    write_results(args, lines, "robust_ranking.md")


if __name__ == "__main__":
    sys.exit(main())
