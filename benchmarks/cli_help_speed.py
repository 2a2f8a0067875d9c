"""Wall time of ``hybridnet-rl SUBCOMMAND --help`` over repeated fresh processes.

Each run is a new ``python -m hybridnet_rl.cli SUBCOMMAND --help`` process (interpreter start
included), timed from spawn to exit; the table gives the median and the slowest of ``--runs``
runs per subcommand, next to a fresh ``python -c "import torch"`` measured the same way in the
same session (the floor that the help used to pay, beside importing torchrl).

Usage::

    python benchmarks/cli_help_speed.py [--runs 10] [--out benchmarks/results/cli_help_speed.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from hybridnet_rl.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]


def wall_times(argv: list[str], runs: int) -> list[float]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    times = []
    for _ in range(runs):
        tic = time.perf_counter()
        subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - tic)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10, help="fresh processes each (default 10)")
    parser.add_argument("--out", type=Path, default=None, help="markdown file (default: print)")
    args = parser.parse_args()
    rows = []
    cases = {f"{name} --help": [name, "--help"] for name in COMMANDS}
    cases["--version"] = ["--version"]
    for label, words in cases.items():
        times = wall_times([sys.executable, "-m", "hybridnet_rl.cli", *words], args.runs)
        rows.append((f"`hybridnet-rl {label}`", times))
    rows.append(
        (
            "`python -c 'import torch'`",
            wall_times([sys.executable, "-c", "import torch"], args.runs),
        )
    )
    lines = [
        "# `--help` wall time",
        "",
        f"`python benchmarks/cli_help_speed.py --runs {args.runs}` on {platform.machine()}, "
        f"Python {platform.python_version()}: each row is {args.runs} fresh processes, timed "
        "from spawn to exit (interpreter start included). Shared machine: the load of other "
        "jobs varies between rows, so compare rows of one run only.",
        "",
        "| command | median (s) | slowest (s) |",
        "|---|---|---|",
    ]
    lines += [f"| {label} | {statistics.median(t):.3f} | {max(t):.3f} |" for label, t in rows]
    text = "\n".join(lines) + "\n"
    if args.out is None:
        print(text)
    else:
        args.out.write_text(text)
        print(text + f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
