"""``hybridnet-rl generate``: write random problems in the reference file format.

A folder that already holds problems is refused unless ``--overwrite`` is given; then the new
set is written into a fresh folder that replaces the old one whole (its other files are kept), so
no problem of an earlier run is left beside the new ones and a failed write changes nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.output import check_out_folder
from hybridnet_rl.commands.problems import add_draw_arguments, draw_problems, generator_from_args
from hybridnet_rl.errors import UserError
from hybridnet_rl.fileio import replace_folder
from hybridnet_rl.limits import check_evaluation, check_seed, team_size
from hybridnet_rl.names import GENERATED

#: Sets of this many problems or more show bars while they are drawn and written.
LONG_SET = 1000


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
    entries = list(args.out.iterdir()) if args.out.is_dir() else []
    odd = next((p for p in entries if p.name.startswith("problem_") and not p.is_file()), None)
    if odd is not None:
        raise UserError(f"--out {args.out}: {odd.name} is not a problem file; move it away first")
    generator = generator_from_args(args, args.scale, args.seed, learning=args.learning)
    check_evaluation(args.count, *team_size(generator))
    long = args.count >= LONG_SET
    specs, what = draw_problems(generator, args.count, progress=long)
    replaced = set(old)
    # the new set is written beside the folder and swapped in whole: a failure (a full disk)
    # leaves the old problems as they were; the folder's other files move across
    with replace_folder(args.out, keep=lambda entry: entry not in replaced) as new:
        paths = save_folder(specs, new, progress=long)
    replaced = f" (replaced {len(old)} old problem files)" if old else ""
    print(f"wrote {len(paths)} {generator.label} problems ({what}) to {args.out}{replaced}")
    return 0
