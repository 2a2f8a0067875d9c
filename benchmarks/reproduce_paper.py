"""Reproduce the paper's Tables I-III (and the learning benchmark) into benchmarks/results/.

    python benchmarks/reproduce_paper.py [--quick] [--out DIR] [--cache DIR] [--no-learning]
        [--checkpoint KEY=NAME_OR_PATH ...]

Same as ``hybridnet-rl benchmark --paper [--quick] --out DIR``. Uses the shipped
checkpoints (training is not part of it); rows without one are printed as not trained.
Checkpoint keys: see ``hybridnet_rl.paper.DEFAULT_CHECKPOINTS``
(e.g. ``--checkpoint hybridnet/small/batch_mean=hybridnet-small``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from _tables import add_output_arguments, output_dir

from hybridnet_rl.paper import DEFAULT_CHECKPOINTS, reproduce


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser, "a few problems (CI, ~1-2 min)")
    parser.add_argument("--cache", type=Path, default=None, help="reuse results stored here")
    parser.add_argument("--no-learning", action="store_true", help="skip the learning benchmark")
    parser.add_argument(
        "--data", type=Path, default=None, help="folder of the sets (default: bundled)"
    )
    parser.add_argument(
        "--checkpoint",
        action="append",
        default=[],
        metavar="KEY=CKPT",
        help=f"row checkpoint, KEY one of {sorted(DEFAULT_CHECKPOINTS)}",
    )
    parser.add_argument("--progress", action="store_true", help="progress bars of every run")
    args = parser.parse_args()
    mapping = {}
    for item in args.checkpoint:
        key, sep, value = item.partition("=")
        if not sep or key not in DEFAULT_CHECKPOINTS:
            parser.error(
                f"--checkpoint {item!r}: want KEY=CKPT, KEY in {sorted(DEFAULT_CHECKPOINTS)}"
            )
        mapping[key] = value
    torch.set_num_threads(1)
    out = output_dir(args)
    return reproduce(
        quick=args.quick,
        out=out,
        checkpoints=mapping,
        data_dir=args.data,
        cache_dir=args.cache,
        learning=not args.no_learning,
        progress=args.progress,
    )


if __name__ == "__main__":
    raise SystemExit(main())
