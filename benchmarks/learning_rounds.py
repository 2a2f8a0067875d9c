"""Learning benchmark: gradual human learning over R = 4 / 10 rounds; myopic CP-SAT vs EDF vs
HybridNet, with a lower bound; writes benchmarks/results/learning_rounds.md and PNGs.

    python benchmarks/learning_rounds.py [--quick] [--out DIR] [--preset medium] [--problems 100]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import torch
from _tables import add_output_arguments, output_dir

from hybridnet_rl.paper.learning import QUICK_LEARNING, LearningSettings, run_learning_benchmark


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser, "a few small problems (CI)")
    parser.add_argument("--preset", default=None, help="generator scale (default medium)")
    parser.add_argument("--problems", type=int, default=None, help="problem count (default 100)")
    parser.add_argument("--checkpoint", default=None, help="HybridNet checkpoint to evaluate")
    args = parser.parse_args()
    torch.set_num_threads(1)
    settings = QUICK_LEARNING if args.quick else LearningSettings()
    if args.preset:
        settings = replace(settings, preset=args.preset)
    if args.problems:
        settings = replace(settings, problems=args.problems)
    mapping = {"hybridnet/gradual": args.checkpoint} if args.checkpoint else None
    out = output_dir(args)
    run_learning_benchmark(quick=args.quick, out=out, settings=settings, checkpoints=mapping)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
