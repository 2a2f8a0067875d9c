"""Labelling throughput of ``hybridnet-rl label``: problems per second by preset and workers.

    python benchmarks/label_speed.py [--presets large,xl] [--num 16] [--time-limit 2]
        [--workers 1,2] [--max-load 3] [--out benchmarks/results/label_speed.md]

Each (preset, workers) pair labels the same ``--num`` problems (seed 0) into a fresh temporary
folder through :func:`hybridnet_rl.labels.write_label_set`, the command's own path, and is
timed from the start (worker processes included) to the last chunk written. A worker count
above 1 is skipped while the 1-minute load average is above ``--max-load`` (a shared machine
whose cores are taken has nothing to run extra workers on); the table says so. The time limit
is wall-clock, so the outcome counts and the throughput depend on the machine and its load;
both are printed with the table.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import torch
from _tables import RESULTS, add_row, emit

from hybridnet_rl.labels import LabelConfig, LabelSet, write_label_set
from hybridnet_rl.problem.generator import get_generator


def measure(preset: str, num: int, time_limit: float, workers: int) -> dict:
    config = LabelConfig.of(get_generator(preset), 0, num, time_limit, chunk_size=num)
    with tempfile.TemporaryDirectory() as tmp:
        tic = time.perf_counter()
        write_label_set(Path(tmp) / "labels", config, workers=workers, progress=False)
        seconds = time.perf_counter() - tic
        summary = LabelSet(Path(tmp) / "labels").summary()
    return {"seconds": seconds, **summary}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default="large,xl")
    parser.add_argument("--num", type=int, default=16, help="problems per run")
    parser.add_argument("--time-limit", type=float, default=2.0)
    parser.add_argument("--workers", default="1,2", help="worker counts to compare")
    parser.add_argument("--max-load", type=float, default=3.0)
    parser.add_argument("--out", type=Path, default=RESULTS / "label_speed.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    counts = [int(w) for w in args.workers.split(",")]
    lines = [
        "# Labelling throughput (`hybridnet-rl label`)",
        "",
        f"`python benchmarks/label_speed.py --presets {args.presets} --num {args.num} "
        f"--time-limit {args.time_limit:g} --workers {args.workers}`: {args.num} generated "
        f"problems (seed 0) per run, CP-SAT with one search worker per process and a "
        f"{args.time_limit:g} s wall-clock limit per problem, on {os.cpu_count()} CPU cores "
        "shared with other jobs (load average: 1-minute value before each run). Time: the "
        "whole run, worker start-up and chunk writing included.",
        "",
        "| preset | workers | load before | problems/s | wall s | CP-SAT s / problem "
        "| optimal | feasible | infeasible | unknown |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for preset in args.presets.split(","):
        for workers in counts:
            load = os.getloadavg()[0]
            if workers > 1 and load > args.max_load:
                add_row(
                    lines,
                    f"| {preset} | {workers} | {load:.1f} | skipped (load above "
                    f"{args.max_load:g}) | | | | | | |",
                )
                continue
            r = measure(preset, args.num, args.time_limit, workers)
            add_row(
                lines,
                f"| {preset} | {workers} | {load:.1f} | {args.num / r['seconds']:.2f} | "
                f"{r['seconds']:.1f} | {r['mean_solve_time']:.2f} | {r.get('optimal', 0)} | "
                f"{r.get('feasible', 0)} | {r.get('infeasible', 0)} | {r.get('unknown', 0)} |",
            )
    emit(lines, args.out)


if __name__ == "__main__":
    main()
