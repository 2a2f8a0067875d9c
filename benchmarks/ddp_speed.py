"""Training steps per second: 2 data-parallel processes (torchrun, gloo) against 1 process.

Every configuration trains on the same total of ``2 * --problems`` problems per step
(``--samples`` episodes each): one process drawing them in one block, one process drawing them
as the two blocks the two ranks draw (the run the ranks match step for step), and
``torchrun --standalone --nproc_per_node 2`` with ``--problems`` per rank. Runs alternate in
fresh processes (``--repeats`` times each) so that load on the machine hits all alike; the
table reports the median of the steps per second over the last ``--steps`` steps (after
``--warmup``). torchrun gives each rank one thread (``OMP_NUM_THREADS=1``); the single
process uses ``--threads`` (default: every core).

Usage::

    python benchmarks/ddp_speed.py --out benchmarks/results/ddp_speed.md
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

#: One timed run: prints ``{"steps_per_s": ...}`` on rank 0.
DRIVER = r"""
import json, os, sys, tempfile, time
import torch
from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.policies import HybridNetPolicy
from hybridnet_rl.trainers import HybridNetTrainer
args = json.loads(sys.argv[1])
if args["threads"]:
    torch.set_num_threads(args["threads"])
steps = args["warmup"] + args["steps"]
stamps = {}
def stamp(trainer, step, values):
    if step in (args["warmup"], steps):
        stamps[step] = time.perf_counter()
torch.manual_seed(0)
env = MultiRoundSchedulingEnv(
    generator=get_generator(args["preset"], num_tasks=(args["tasks"], args["tasks"])),
    settings=RunSettings(rounds=args["rounds"]),
)
with tempfile.TemporaryDirectory() as out:
    trainer = HybridNetTrainer(
        HybridNetPolicy(), env, num_problems=args["problems"], num_blocks=args["blocks"],
        num_samples=args["samples"], steps=steps, out_dir=out, progress=False,
        callbacks=[stamp],
    )
    trainer.fit()
if trainer.is_main:
    span = stamps[steps] - stamps[args["warmup"]]
    print(json.dumps({"steps_per_s": args["steps"] / span}))
"""


def timed(launcher: list[str], args: dict) -> float:
    out = subprocess.run(
        [*launcher, "-c", DRIVER, json.dumps(args)], check=True, capture_output=True, text=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])["steps_per_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--problems", type=int, default=8, help="problems per rank and step")
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--preset", default="small")
    parser.add_argument("--tasks", type=int, default=10, help="tasks per problem (fixed)")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    parser.add_argument("--out", type=Path)
    opts = parser.parse_args()
    base = {
        k: getattr(opts, k) for k in ("samples", "preset", "tasks", "rounds", "warmup", "steps")
    }
    python = [sys.executable]
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone"]
    torchrun += ["--nproc_per_node", "2", "--no-python", sys.executable]
    runs = {
        "1 process, 1 block": (python, {"problems": 2 * opts.problems, "blocks": 1}),
        "1 process, 2 blocks": (python, {"problems": 2 * opts.problems, "blocks": 2}),
        "2 processes (torchrun, gloo)": (torchrun, {"problems": opts.problems, "blocks": 1}),
    }
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(opts.repeats):
        for name, (launcher, extra) in runs.items():
            threads = 0 if launcher is torchrun else opts.threads
            rates[name].append(timed(launcher, {**base, **extra, "threads": threads}))
            print(f"{name}: {rates[name][-1]:.3f} steps/s", flush=True)
    ref = statistics.median(rates["1 process, 1 block"])
    lines = [
        "# Data-parallel training speed (CPU)",
        "",
        f"HybridNetPolicy() (default size), `{opts.preset}` generator with {opts.tasks} tasks, "
        f"{opts.rounds} rounds, {2 * opts.problems} problems x {opts.samples} samples per step "
        f"in total, batch_mean baseline; median of {opts.repeats} runs of {opts.steps} timed "
        f"steps after {opts.warmup} warm-up; {os.cpu_count()} cores "
        f"({platform.processor() or platform.machine()}), shared with other jobs. The single "
        f"process uses {opts.threads} threads, each torchrun rank 1.",
        "",
        "| run | steps/s | vs 1 process, 1 block | runs |",
        "|---|---:|---:|---|",
    ]
    for name, values in rates.items():
        med = statistics.median(values)
        runs_text = ", ".join(f"{v:.3f}" for v in values)
        lines.append(f"| {name} | {med:.3f} | {med / ref:.2f} | {runs_text} |")
    lines += ["", "Command: `python benchmarks/ddp_speed.py " + " ".join(sys.argv[1:]) + "`", ""]
    text = "\n".join(lines)
    print(text)
    if opts.out:
        opts.out.write_text(text)


if __name__ == "__main__":
    main()
