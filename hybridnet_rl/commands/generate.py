"""``hybridnet-rl generate``: write random problems in the reference file format.

A folder that already holds problems is refused unless ``--overwrite`` is given; then its old
problem files are removed first, so no problem of an earlier run is left beside the new ones.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.common import (
    GENERATED,
    add_draw_arguments,
    check_out_folder,
    check_seed,
    draw_problems,
    generator_from_args,
)
from hybridnet_rl.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_draw_arguments(parser, GENERATED)
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the problems of a folder that already holds some (all of them are removed)",
    )


def run(args: argparse.Namespace) -> int:
    from hybridnet_rl.problem.io import problem_set_files, save_folder

    if args.count < 1:
        raise UserError("--count must be at least 1")
    check_seed(args.seed)
    check_out_folder(args.out)
    old = problem_set_files(args.out) if args.out.is_dir() else []
    if old and not args.overwrite:
        raise UserError(
            f"--out {args.out}: already holds problems ({len(old)} files); pass --overwrite to "
            "replace them or choose another folder"
        )
    generator = generator_from_args(args, args.scale, args.seed, learning=args.learning)
    specs, what = draw_problems(generator, args.count)
    for path in old:
        path.unlink()
    paths = save_folder(specs, args.out)
    replaced = f" (replaced {len(old)} old problem files)" if old else ""
    print(f"wrote {len(paths)} {generator.label} problems ({what}) to {args.out}{replaced}")
    return 0
