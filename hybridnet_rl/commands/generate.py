"""``hybridnet-rl generate``: write random problems in the reference file format."""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.common import add_team_arguments, generator_from_args
from hybridnet_rl.errors import UserError
from hybridnet_rl.generator import LEARNING_SETTINGS, PRESETS
from hybridnet_rl.io import save_folder


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scale", choices=list(PRESETS), default="small")
    parser.add_argument("--count", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--learning", choices=LEARNING_SETTINGS, default="reference")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    add_team_arguments(parser)


def run(args: argparse.Namespace) -> int:
    if args.count < 1:
        raise UserError("--count must be at least 1")
    generator = generator_from_args(args, args.scale, args.seed, learning=args.learning)
    paths = save_folder(generator.sample(args.count), args.out)
    print(f"wrote {len(paths)} {generator.label} problems ({generator.describe()}) to {args.out}")
    return 0
