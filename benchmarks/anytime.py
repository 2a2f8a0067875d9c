"""Anytime benchmark on S, M, L, XL and XXL: which method is best for a given time budget.

Per scale, generated problems (seed 0, one round, exact semantics) and every method at a ladder
of effort settings (:mod:`hybridnet_rl.anytime`): CP-SAT (1 worker) at time limits up to the
scale's cap, the GA by generations, EDF, and the shipped policies greedy and at best-of-K.
Writes ``anytime.md`` (one table per scale and the best choice per budget),
``anytime_<scale>.png`` and ``anytime.json`` under ``--out``, after every scale. The committed
run (``benchmarks/results/anytime*``) used the settings below on the shared 2-core CPU, one torch
thread; the CPU budget set the problem counts, the CP-SAT caps and the largest K at XL and XXL.

    nice python benchmarks/anytime.py [--scales small,medium] [--out benchmarks/results]
        [--cache DIR] [--cpsat-only]

``--cache DIR`` keeps CP-SAT's longest run per scale (most of the benchmark's time) and reuses it
on the same problems; ``--cpsat-only`` only fills that cache, so a later run adding methods
reads CP-SAT's curve, wall times included, from the run that filled it.

Single scales are also ``hybridnet-rl benchmark --anytime --generate xl:10 --methods
edf,genetic,hybridnet:hybridnet-medium-greedy-rollout --time-limit 20 --samples 16 --out DIR``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch

from hybridnet_rl.anytime import MethodSpec, anytime_points, markdown, plot
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.problem.generator import get_generator

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class ScaleSettings:
    """What one scale of the committed run measures."""

    count: int
    time_cap: float  # largest CP-SAT limit (s)
    generations: tuple[int, ...]
    policies: dict[str, int] = field(default_factory=dict)  # "policy:checkpoint" -> largest K


SETTINGS: dict[str, ScaleSettings] = {
    "small": ScaleSettings(
        20,
        60.0,
        (0, 1, 2, 5, 10, 20, 50, 100),
        {
            "hybridnet:hybridnet": 256,
            "hybridnet-search": 16,
            "hybridnet:hybridnet-small": 256,
            "hetgat:hetgat-small-batch-mean": 64,
        },
    ),
    "medium": ScaleSettings(
        20,
        60.0,
        (0, 1, 2, 5, 10, 20, 50, 100),
        {
            "hybridnet:hybridnet": 256,
            "hybridnet-search": 16,
            "hybridnet:hybridnet-medium": 256,
            "hetgat:hetgat-small-batch-mean": 16,
        },
    ),
    "large": ScaleSettings(
        10,
        60.0,
        (0, 1, 2, 5, 10, 20, 50, 100),
        {
            "hybridnet:hybridnet": 256,
            "hybridnet-search": 16,
            "hybridnet:hybridnet-medium-greedy-rollout": 256,
        },
    ),
    "xl": ScaleSettings(
        10,
        60.0,
        (0, 1, 5, 20, 50),
        {
            "hybridnet:hybridnet": 256,
            "hybridnet-search": 16,
            "hybridnet:hybridnet-medium-greedy-rollout": 256,
        },
    ),
    "xxl": ScaleSettings(
        5,
        60.0,
        (0, 1, 5, 20, 50),
        {
            "hybridnet:hybridnet": 256,
            "hybridnet-search": 16,
            "hybridnet:hybridnet-medium-greedy-rollout": 256,
        },
    ),
}


def run_scale(
    scale: str, s: ScaleSettings, seed: int, progress: bool, cache, cpsat_only: bool = False
) -> tuple[str, list]:
    gen = get_generator(scale, seed=seed)
    problems = gen(s.count)
    methods = [] if cpsat_only else [MethodSpec("edf"), MethodSpec("genetic")]
    for text, k in ({} if cpsat_only else s.policies).items():
        spec = MethodSpec.parse(text)
        spec.max_samples = k
        methods.append(spec)
    tic = time.perf_counter()
    points = anytime_points(
        problems,
        methods,
        max_time_limit=s.time_cap,
        generations=s.generations,
        settings=RunSettings(seed=seed),
        progress=progress,
        log=lambda line: print(f"[{scale}] {line}", flush=True),
        cache_dir=cache,
    )
    title = (
        f"{scale}: {s.count} generated problems ({gen.describe()}, seed {seed}), 1 round, exact "
        f"semantics; CP-SAT 1 worker up to {s.time_cap:g} s"
    )
    print(f"[{scale}] {time.perf_counter() - tic:.0f} s wall", flush=True)
    return title, points


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", default=",".join(SETTINGS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    parser.add_argument("--progress", action="store_true")
    parser.add_argument("--cache", type=Path, default=None, help="keep/reuse CP-SAT's runs here")
    parser.add_argument("--cpsat-only", action="store_true", help="only fill --cache")
    parser.add_argument(
        "--quick", action="store_true", help="smoke run: 2 problems, CP-SAT 0.5 s, K <= 2"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    sections, payload = [], {}
    for scale in args.scales.split(","):
        s = SETTINGS[scale]
        if args.quick:
            s = ScaleSettings(2, 0.5, (0, 1), {policy: 2 for policy in s.policies})
        title, points = run_scale(scale, s, args.seed, args.progress, args.cache, args.cpsat_only)
        if args.cpsat_only:
            continue
        sections.append(markdown(points, title))
        plot(points, args.out / f"anytime_{scale}.png", title)
        payload[scale] = {"title": title, "points": [vars(p) for p in points]}
        # Written after every scale, so a long run leaves its finished scales behind.
        (args.out / "anytime.md").write_text("\n\n".join(sections) + "\n")
        (args.out / "anytime.json").write_text(json.dumps(payload, indent=1))
    print("\n\n".join(sections))


if __name__ == "__main__":
    main()
