"""What the benchmark scripts share: where results go, and what happens to a measured table.

The scripts import it as a sibling module (``python benchmarks/<script>.py`` puts this folder
first on ``sys.path``); the package itself comes from the installed ``hybridnet_rl``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hybridnet_rl.paper import QUICK_OUT_DIR

RESULTS = Path(__file__).resolve().parent / "results"
QUICK_OUT = Path(__file__).resolve().parents[1] / QUICK_OUT_DIR


def add_output_arguments(parser: argparse.ArgumentParser, quick_help: str) -> None:
    """``--quick`` (a CI-sized run, described by ``quick_help``) and ``--out DIR``."""
    parser.add_argument("--quick", action="store_true", help=quick_help)
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"default benchmarks/results (--quick: {QUICK_OUT_DIR})",
    )


def output_dir(args: argparse.Namespace) -> Path:
    """``--out``, else benchmarks/results, or the quick-run folder with ``--quick``."""
    return args.out or (QUICK_OUT if args.quick else RESULTS)


def add_row(lines: list[str], row: str) -> None:
    """Append a measured row to the table and print it at once (long runs show progress)."""
    lines.append(row)
    print(row, flush=True)


def emit(lines: list[str], out: Path | None) -> str:
    """Print the whole table (its rows were printed while measuring) and write it to ``out``."""
    text = "\n".join(lines)
    print("\n" + text)
    if out:
        out.write_text(text + "\n")
    return text
