"""``hybridnet-rl label``: solve generated problems with CP-SAT and store them as a label set.

The problems are drawn like ``generate`` draws them (a preset, ``--tasks/--robots/--humans``);
problem ``i`` comes from ``(--seed, i)`` alone. ``--workers W`` processes each run CP-SAT with
one search worker for at most ``--time-limit`` seconds per problem. Chunks of ``--chunk-size``
problems are written as tensordict memmaps (:mod:`hybridnet_rl.labels`), so a run that was
killed continues where it stopped when the same command is run again (``--workers`` may
change); the same ``--out`` with other problems, time limit or chunk size is refused.
``--ray ADDRESS`` labels the chunks on a Ray cluster instead (:mod:`hybridnet_rl.distributed_ray`),
with the same labels.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from hybridnet_rl.commands.output import check_out_folder
from hybridnet_rl.commands.problems import add_draw_arguments, generator_from_args
from hybridnet_rl.commands.runs import check_time_limit, check_workers
from hybridnet_rl.distributed_ray import add_ray_argument, connect
from hybridnet_rl.errors import UserError
from hybridnet_rl.limits import check_label_size, check_seed, team_size
from hybridnet_rl.names import PRESETS

if TYPE_CHECKING:
    from hybridnet_rl.labels import LabelConfig

#: Defaults: CP-SAT's seconds per problem, problems per chunk.
DEFAULT_TIME_LIMIT = 10.0
DEFAULT_CHUNK_SIZE = 32


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_draw_arguments(parser, tuple(PRESETS), scale_dest="preset", count_dest="num")
    parser.add_argument(
        "--time-limit",
        type=float,
        default=DEFAULT_TIME_LIMIT,
        help=f"CP-SAT seconds per problem (default {DEFAULT_TIME_LIMIT:g})",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="worker processes, each CP-SAT with 1 search worker (default 1)",
    )
    parser.add_argument(
        "--chunk-size",
        type=int,
        default=DEFAULT_CHUNK_SIZE,
        help=f"problems per stored chunk; a kill loses at most one (default {DEFAULT_CHUNK_SIZE})",
    )
    add_ray_argument(parser)
    parser.add_argument("--out", type=Path, required=True, help="label folder")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def label_config(args: argparse.Namespace) -> LabelConfig:
    """The :class:`LabelConfig` of the command line (every argument checked)."""
    from hybridnet_rl.labels import LabelConfig

    if args.num < 1:
        raise UserError(f"--num {args.num}: must be at least 1")
    check_seed(args.seed)
    check_time_limit(args.time_limit)
    check_workers(args.workers)
    if args.chunk_size < 1:
        raise UserError(f"--chunk-size {args.chunk_size}: must be at least 1")
    generator = generator_from_args(args, args.preset, args.seed, learning=args.learning)
    check_label_size(args.num, args.chunk_size, *team_size(generator))
    return LabelConfig.of(generator, args.seed, args.num, float(args.time_limit), args.chunk_size)


def run(args: argparse.Namespace) -> int:
    from hybridnet_rl.labels import LabelError, LabelSet, write_label_set
    from hybridnet_rl.outcomes import OUTCOMES

    config = label_config(args)
    check_out_folder(args.out)
    if args.ray is not None:
        if args.workers != 1:
            raise UserError(f"--workers {args.workers}: not with --ray (a task per CPU there)")
        connect(args.ray)  # before the folder is made
    try:
        written = write_label_set(
            args.out, config, workers=args.workers, progress=not args.no_progress, ray=args.ray
        )
        summary = LabelSet(args.out).summary()
    except LabelError as err:
        raise UserError(f"--out {err}") from None
    counts = ", ".join(f"{summary[name]} {name}" for name in OUTCOMES if name in summary)
    what = f"{config.num} {config.label} problems ({config.make_generator().describe()})"
    verb = "labelled" if written else "already labelled"
    print(
        f"{verb} {what} in {args.out}: {counts}; CP-SAT {summary['mean_solve_time']:.2f} s per "
        f"problem on average (limit {config.time_limit:g} s)"
    )
    return 0
