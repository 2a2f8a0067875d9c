"""What the benchmark scripts share: where results go, and what happens to a measured table.

The scripts import it as a sibling module (``python benchmarks/<script>.py`` puts this folder
first on ``sys.path``); the package itself comes from the installed ``hybridnet_rl``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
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


def run_rows(batch, settings, rounds: int, rows) -> dict[str, tuple]:
    """Run each ``(label, method, options, sampled)`` row on ``batch`` (sampled rows for
    ``rounds`` rounds, the others one): label -> (result, process CPU seconds per problem and
    round, the method)."""
    from hybridnet_rl.evaluation import run_method
    from hybridnet_rl.methods import build_method

    out = {}
    for label, name, options, sampled in rows:
        run_settings = settings.replace(rounds=rounds if sampled else 1)
        method = build_method(name, run_settings, warn_ignored=False, **options)
        cpu = time.process_time()
        result = run_method(method, batch, run_settings, name=label, progress=False)
        out[label] = (result, (time.process_time() - cpu) / result.makespan.numel(), method)
    return out


def quality_row(scale: str, label: str, s: dict, cpu: float) -> str:
    """``| scale | row | feasible % | adjusted | feasible makespan | gap % | CPU s | wall s |``."""
    return (
        f"| {scale} | {label} | {s['feasibility_pct']:.2f} | {s['adjusted_makespan']:.2f} | "
        f"{s['feasible_makespan']:.2f} | {s.get('gap_to_optimum_pct', math.nan):.2f} | "
        f"{cpu:.3f} | {s['runtime_per_problem_s']:.3f} |"
    )


def add_summaries(
    lines: list[str], results: dict, scale: str, runs: dict, optimum, note=None
) -> None:
    """Summarize each of :func:`run_rows`' ``runs`` against ``optimum`` into
    ``results[(scale, label)]`` and a table row; ``note(method)`` fills a last column."""
    for label, (result, cpu, method) in runs.items():
        s = result.summary(optimum)
        results[(scale, label)] = s
        row = quality_row(scale, label, s, cpu)
        add_row(lines, row if note is None else f"{row} {note(method)} |")


def command_line(script: str, argv: list[str] | None) -> str:
    """How the script was called, for a results file's first line."""
    return f"`python benchmarks/{script} {' '.join(sys.argv[1:] if argv is None else argv)}`"


def wall_note(tic: float) -> str:
    """`` (12.3 min wall, load average 2.1 at the end, one torch thread). ``"""
    load = os.getloadavg()[0]
    return (
        f" ({(time.time() - tic) / 60:.1f} min wall, load average {load:.1f} at the end, "
        "one torch thread). "
    )


def write_results(args: argparse.Namespace, lines: list[str], name: str) -> None:
    """Print the results and write them to ``name`` in :func:`output_dir`."""
    out = output_dir(args)
    out.mkdir(parents=True, exist_ok=True)
    emit(lines, out / name)
