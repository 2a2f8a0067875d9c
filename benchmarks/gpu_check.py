"""Decode latency and throughput at K = 16-1024, and training steps per second, on CUDA and the CPU.

A prepared check for a machine with a GPU (it runs on a CPU-only machine too: the CUDA rows are
then skipped with a note). Two tables:

- **Decode**: the shipped generalist ``hybridnet`` (its checkpoint, deadline mask, dynamic and
  assignment features) schedules one generated ``N``-task problem (``large`` preset's team,
  seed 0) by ``best_of_k`` with ``K`` samples, under inference mode: encoder, ``N`` decode steps
  over ``K`` rows and the ranking. Latency is the median wall time of ``--repeats`` calls after
  one warm-up (CUDA synchronised), throughput the sampled schedules per second (``K`` over the
  latency).
- **Training**: ``experiment=hybridnet``'s recipe (the shipped generalist's own trainer, batch
  and loss) on ``trainer.device``: the wall time of ``--steps`` steps after ``--warmup``, between
  two step callbacks (the validation at the end is not timed).

The CPU rows use every thread torch has (the table says how many) and the compiled step kernels
when numba is installed. One command on the GPU machine::

    python benchmarks/gpu_check.py --out benchmarks/results/gpu_check.md

``--quick`` is a small run (K = 16 and 64 at N = 50, one step of CI's tiny recipe) that checks
the script works.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import torch
from _tables import add_row, emit

from hybridnet_rl import step_kernels
from hybridnet_rl.checkpoints import load_policy, resolve_checkpoint
from hybridnet_rl.problem.generator import get_generator

CHECKPOINT = "hybridnet"
RECIPE = "experiment=hybridnet"
#: ``--quick``'s recipe: CI's tiny problems and policy.
QUICK_RECIPE = "experiment=ci"


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def decode_ms(device: torch.device, n: int, k: int, repeats: int) -> float:
    """Median wall milliseconds of one ``best_of_k`` call on one ``n``-task problem."""
    policy = load_policy(resolve_checkpoint(CHECKPOINT)).to(device).eval()
    td = get_generator("large", num_tasks=(n, n), seed=0)(1).to(device)
    gen = torch.Generator(device=device).manual_seed(0)
    times = []
    with torch.inference_mode():
        for i in range(repeats + 1):
            synchronize(device)
            tic = time.perf_counter()
            policy(td.clone(), decode="best_of_k", num_samples=k, generator=gen)
            synchronize(device)
            if i:  # the first call warms up (allocator, kernels, cuBLAS handles)
                times.append(time.perf_counter() - tic)
    return 1000 * statistics.median(times)


def train_steps_per_s(device: torch.device, recipe: str, warmup: int, steps: int) -> float:
    """Steps per second of the ``recipe``'s trainer on ``device``."""
    from hybridnet_rl.trainers.build import build_trainer, compose_config

    overrides = [recipe, f"trainer.steps={warmup + steps}", f"trainer.device={device}"]
    cfg = compose_config(overrides)
    stamps: dict[int, float] = {}

    def stamp(trainer, step, values) -> None:
        if step in (warmup, warmup + steps):
            synchronize(device)
            stamps[step] = time.perf_counter()

    with tempfile.TemporaryDirectory() as out:
        build_trainer(cfg, out, callbacks=[stamp]).fit()
    return steps / (stamps[warmup + steps] - stamps[warmup])


def devices() -> tuple[list[torch.device], str]:
    """The devices to measure, and a note on what was skipped."""
    found = [torch.device("cpu")]
    if torch.cuda.is_available():
        found.append(torch.device("cuda"))
        return found, ""
    return found, "No CUDA device on this machine: the CUDA rows are skipped."


def describe(device: torch.device) -> str:
    if device.type == "cuda":
        return f"cuda ({torch.cuda.get_device_name(device)})"
    kernels = "compiled step kernels" if step_kernels.available() else "torch step code"
    return f"cpu ({torch.get_num_threads()} threads, {kernels})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100, help="tasks of the decoded problem")
    parser.add_argument("--ks", default="16,64,256,1024")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2, help="training steps not timed")
    parser.add_argument("--steps", type=int, default=5, help="training steps timed")
    parser.add_argument("--no-train", action="store_true", help="the decode table only")
    parser.add_argument("--recipe", default=RECIPE, help="the trained recipe (hydra override)")
    parser.add_argument(
        "--quick", action="store_true", help=f"K = 16, 64 at N = 50, 1 step of {QUICK_RECIPE}"
    )
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    if args.quick:
        args.n, args.ks, args.repeats, args.warmup, args.steps = 50, "16,64", 2, 1, 1
        args.recipe = QUICK_RECIPE
    ks = [int(k) for k in args.ks.split(",")]
    found, note = devices()
    load = os.getloadavg()
    lines = [
        f"`python benchmarks/gpu_check.py{' --quick' if args.quick else ''}`: torch "
        f"{torch.__version__}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, load average {load[0]:.2f} at the start.",
        "",
    ]
    if note:
        lines += [note, ""]
    lines += [
        f"Decode: `{CHECKPOINT}` best-of-K on one {args.n}-task problem, median wall ms of "
        f"{args.repeats} calls after a warm-up; throughput in sampled schedules per second.",
        "",
        "| device | K | latency ms | schedules / s |",
        "|---|---|---|---|",
    ]
    for device in found:
        for k in ks:
            ms = decode_ms(device, args.n, k, args.repeats)
            add_row(lines, f"| {describe(device)} | {k} | {ms:.1f} | {1000 * k / ms:.0f} |")
    if not args.no_train:
        lines += [
            "",
            f"Training: `{args.recipe}` (its batch and loss), {args.steps} steps timed after "
            f"{args.warmup}.",
            "",
            "| device | steps / s | s / step |",
            "|---|---|---|",
        ]
        for device in found:
            rate = train_steps_per_s(device, args.recipe, args.warmup, args.steps)
            add_row(lines, f"| {describe(device)} | {rate:.3f} | {1 / rate:.2f} |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
