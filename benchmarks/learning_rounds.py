"""Learning benchmark: human learning over R rounds; myopic CP-SAT, EDF and the generalist
HybridNet against the learning-aware anchors (cpsat-rounds, cpsat-rolling), with bounds; writes
benchmarks/results/learning_anchors.md and PNGs.

    python benchmarks/learning_rounds.py [--quick] [--out DIR] [--scales small:20,medium:20]
        [--rounds 4,10] [--methods cpsat,cpsat-rounds,...] [--stochastic] [--learning reference]
        [--time-limit 10] [--budgets 1,10,60 --budget-problems 3] [--cache DIR]

``--methods`` takes any registered method name, so a learning-aware policy is one more entry
(e.g. ``--methods cpsat,cpsat-rounds,cpsat-rolling,hybridnet,hybridnet-learning,edf``).
``--legacy`` runs the older single-table version (learning_rounds.md, as the paper runner does).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import torch
from _tables import add_output_arguments, output_dir

from hybridnet_rl.paper.learning import QUICK_LEARNING, LearningSettings, run_learning_benchmark
from hybridnet_rl.paper.learning_anchors import AnchorSettings, run_anchors_benchmark

QUICK = AnchorSettings(
    scales=(("small", 2),),
    rounds=(2, 3),
    methods=("cpsat", "cpsat-rounds", "cpsat-rolling", "edf"),
    time_limit=2.0,
    rolling_time_limit=1.0,
    myopic_time_limit=1.0,
    samples=2,
    budgets=(0.5, 2.0),
    budget_problems=1,
    budget_rounds=2,
)


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(",") if v)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser, "a few small problems (CI)")
    parser.add_argument(
        "--scales", default=None, help="PRESET:COUNT,... (default small:20,medium:20)"
    )
    parser.add_argument("--rounds", default=None, help="episode lengths (default 4,10)")
    parser.add_argument("--methods", default=None, help="comma-separated method names (rows)")
    parser.add_argument("--learning", choices=("gradual", "reference"), default=None)
    parser.add_argument(
        "--stochastic", action="store_true", help="stochastic humans + noisy estimator"
    )
    parser.add_argument("--time-limit", type=float, default=None, help="cpsat-rounds s / problem")
    parser.add_argument(
        "--rolling-time-limit", type=float, default=None, help="s / problem / round"
    )
    parser.add_argument("--myopic-time-limit", type=float, default=None, help="s / problem / round")
    parser.add_argument(
        "--budgets", default=None, help="cpsat-rounds time limits of the budget table"
    )
    parser.add_argument("--budget-problems", type=int, default=None)
    parser.add_argument("--cache", default=None, help="folder of finished runs, reused (resume)")
    parser.add_argument("--legacy", action="store_true", help="the older learning_rounds.md run")
    parser.add_argument("--checkpoint", default=None, help="--legacy: HybridNet checkpoint")
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = output_dir(args)
    if args.legacy:
        settings = QUICK_LEARNING if args.quick else LearningSettings()
        mapping = {"hybridnet/gradual": args.checkpoint} if args.checkpoint else None
        run_learning_benchmark(quick=args.quick, out=out, settings=settings, checkpoints=mapping)
        return 0
    s = QUICK if args.quick else AnchorSettings()
    changes = {}
    if args.scales:
        pairs = [part.split(":") for part in args.scales.split(",")]
        changes["scales"] = tuple((p, int(n)) for p, n in pairs)
    if args.rounds:
        changes["rounds"] = tuple(int(v) for v in args.rounds.split(","))
    if args.methods:
        changes["methods"] = tuple(args.methods.split(","))
    if args.learning:
        changes["learning"] = args.learning
    if args.stochastic:
        changes.update(stochastic=True, estimator_noise=True)
    for key in ("time_limit", "rolling_time_limit", "myopic_time_limit", "budget_problems"):
        if getattr(args, key) is not None:
            changes[key] = getattr(args, key)
    if args.budgets is not None:
        changes["budgets"] = _floats(args.budgets)
    run_anchors_benchmark(replace(s, **changes), out=out, cache=args.cache)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
