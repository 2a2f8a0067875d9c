"""The mixture generator (``env=mix``): how often the reference rejection accepts a draw, by
team and size, and how long a training step's problems take to draw.

    python benchmarks/mixture_generator.py [--attempts 150] [--step 64] [--seeds 3]
        [--out benchmarks/results/mixture_generator.md]

Acceptance: the share of single-problem draws that ``rejection="problem"`` accepts at the first
try (``max_tries=1``, public API only: a refused draw raises ``GenerationError``), over
``--attempts`` draws per cell. Draw time: ``--step`` problems of one component through
:class:`~hybridnet_rl.problem.mixture.MixtureGenerator` (what one training step draws), on one
thread,
median and maximum over ``--seeds`` seeds; the first row is the largest component ``env=mix``
can draw, with the rejection rule the mixture picks for it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import torch
from _tables import RESULTS, add_row, emit

from hybridnet_rl.problem.generator import GenerationError, ProblemGenerator
from hybridnet_rl.problem.mixture import MIXTURES, PROBLEM_REJECTION_MAX_ROBOTS, MixtureGenerator


def acceptance(n: int, robots: int, humans: int, attempts: int) -> float:
    gen = ProblemGenerator((n, n), robots, humans, rejection="problem", max_tries=1, seed=0)
    accepted = 0
    for _ in range(attempts):
        try:
            gen.sample(1)
            accepted += 1
        except GenerationError:
            pass
    return accepted / attempts


def draw_seconds(component: dict, count: int, seeds: int) -> list[float]:
    times = []
    for seed in range(seeds):
        gen = MixtureGenerator(components=[component], seed=seed)
        tic = time.perf_counter()
        gen(count)
        times.append(time.perf_counter() - tic)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--attempts", type=int, default=150)
    parser.add_argument("--step", type=int, default=64, help="problems per training step")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS / "mixture_generator.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    lines = [
        "# The mixture generator (`env=mix`)",
        "",
        f"`python benchmarks/mixture_generator.py --attempts {args.attempts} --step {args.step} "
        f"--seeds {args.seeds}`, one thread, on {os.cpu_count()} CPU cores shared with other "
        f"jobs (1-minute load average at the start: {os.getloadavg()[0]:.1f}).",
        "",
        '## Acceptance of `rejection="problem"` at the first draw',
        "",
        f"Share of {args.attempts} single-problem draws whose deadlines and waits the reference "
        "rule accepts at once (1 / share = expected draws per problem). The mixture uses it for "
        f"teams of at most {PROBLEM_REJECTION_MAX_ROBOTS} robots, `task` above.",
        "",
        "| tasks | robots | humans 0 | humans 4 | humans 8 |",
        "|---|---|---|---|---|",
    ]
    for n in (20, 200):
        for robots in (1, 2, 3, 4, 8):
            shares = [acceptance(n, robots, h, args.attempts) for h in (0, 4, 8)]
            add_row(lines, f"| {n} | {robots} | " + " | ".join(f"{s:.1%}" for s in shares) + " |")
    hi = MIXTURES["mix"]["num_tasks"][1]
    top = MIXTURES["mix"]["num_robots"][1], MIXTURES["mix"]["num_humans"][1]
    lo = round(hi * 0.9)
    lines += [
        "",
        f"## Draw time of one training step ({args.step} problems)",
        "",
        "| component | rejection | median s | max s |",
        "|---|---|---|---|",
    ]
    cases = [
        ((lo, hi), *top, None),  # the largest component env=mix draws, its own rule
        ((lo, hi), 8, 8, "problem"),
        ((lo, hi), 2, 0, None),  # the hardest the problem rule is kept for
        ((lo, hi), 3, 0, "problem"),  # the first team the rule gives to task instead
        ((lo, hi), 3, 0, None),
        ((9, 11), 2, 2, None),
    ]
    for tasks, robots, humans, rule in cases:
        component = {"num_tasks": list(tasks), "num_robots": robots, "num_humans": humans}
        if rule is not None:
            component["rejection"] = rule
        gen = MixtureGenerator(components=[component])
        used = gen.component.rejection
        try:
            times = draw_seconds(component, args.step, args.seeds)
            cells = f"{statistics.median(times):.2f} | {max(times):.2f}"
        except GenerationError:
            cells = "gave up (max_tries) | "
        label = f"{tasks[0]}-{tasks[1]} tasks, {robots} + {humans}"
        add_row(lines, f"| {label} | {used}{'' if rule else ' (mixture rule)'} | {cells} |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
