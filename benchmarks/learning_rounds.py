"""Learning benchmark: gradual human learning over R = 4 / 10 rounds; myopic CP-SAT vs EDF vs
HybridNet, with a lower bound; writes benchmarks/results/learning_rounds.md and PNGs.

    python benchmarks/learning_rounds.py [--quick] [--out DIR] [--preset medium] [--problems 100]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import torch

from hybridnet_rl.paper import QUICK_OUT_DIR
from hybridnet_rl.paper.learning import QUICK_LEARNING, LearningSettings, run_learning_benchmark

RESULTS = Path(__file__).resolve().parent / "results"
QUICK_OUT = Path(__file__).resolve().parents[1] / QUICK_OUT_DIR


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few small problems (CI)")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"default benchmarks/results (--quick: {QUICK_OUT_DIR})",
    )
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
    out = args.out or (QUICK_OUT if args.quick else RESULTS)
    run_learning_benchmark(quick=args.quick, out=out, settings=settings, checkpoints=mapping)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
