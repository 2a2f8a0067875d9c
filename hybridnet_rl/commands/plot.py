"""``hybridnet-rl plot``: training curves of one or more run folders, as one image.

Three panels side by side (training reward, validation adjusted makespan, gap to the CP-SAT
optimum), one colour per run (:mod:`hybridnet_rl.curves`). The run's table of every
logged scalar is ``RUN_DIR/metrics.csv``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.commands.output import check_image_path
from hybridnet_rl.errors import UserError

#: The command line imports torch for commands that use it; plot reads CSV files alone.
USES_TORCH = False


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR", help="training runs")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="image file (default: RUN_DIR/curves.png for one run; required for several)",
    )
    parser.add_argument(
        "--labels", default=None, help="comma-separated legend names (default: folder names)"
    )


def run(args: argparse.Namespace) -> int:
    from hybridnet_rl.curves import CurvesError, plot_runs

    if args.out is None and len(args.runs) > 1:
        raise UserError("--out is required with several run folders")
    out = args.out or args.runs[0] / "curves.png"
    check_image_path(out)
    labels = None
    if args.labels is not None:
        labels = [label.strip() for label in args.labels.split(",")]
        if len(labels) != len(args.runs):
            raise UserError(f"--labels names {len(labels)} runs, but {len(args.runs)} are given")
    try:
        plot_runs(args.runs, out, labels)
    except CurvesError as err:
        raise UserError(str(err)) from None
    print(f"wrote {out}")
    return 0
