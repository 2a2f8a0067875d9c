"""Policy speed: HybridNet vs the step-based HetGAT scheduler, best-of-K decoding on CPU.

For each scale (small/medium: the reference test sets; large: 200 generated problems) and each
``K``, times ``rounds`` calls of ``policy(td, decode="best_of_k", num_samples=K)`` on the whole
batch (sampling, and the evaluator ranking the ``K`` samples under the estimated durations), and
reports schedules per second (``problems x rounds x K`` sampled schedules) and seconds per
problem per round. HetGAT re-encodes after every pick, so it is timed on a subset of at most
``--hetgat-rows`` sampled rows per call (its cost per problem does not depend on the batch size
once the batch fills the cores); the ratio column is HetGAT's seconds per problem over
HybridNet's, measured in the same run. Untrained policies with the paper's architecture (8
heads) are timed: the weights do not change the cost.

Finally the headline check: the whole small test set, 200 problems x 4 rounds x K = 16, through
the evaluation path (environment included).

    python benchmarks/policy_speed.py [--threads 2] [--ks 1,16,128] [--out FILE]

On a shared machine use ``--threads 1``: oversubscribed intra-op threads wait on each other.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from _tables import add_row, emit

from hybridnet_rl.constants import DEFAULT_ROUNDS
from hybridnet_rl.data import PAPER_SETS
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import run_method
from hybridnet_rl.methods import PolicyMethod
from hybridnet_rl.policies import get_policy
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.problem.io import load_data
from hybridnet_rl.problem.spec import problem_batch


def load_scale(scale: str, count: int):
    if scale in PAPER_SETS:
        return problem_batch(load_data(f"paper:{scale}", limit=count))
    return problem_batch(get_generator(scale, seed=0).sample(count))


def seconds(policy, td, k: int, rounds: int, seed: int = 0) -> tuple[float, float]:
    """Wall-clock and process CPU seconds of ``rounds`` best-of-``k`` calls."""
    gen = torch.Generator().manual_seed(seed)
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(rounds):
        policy(td, decode="best_of_k", num_samples=k, generator=gen)
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    parser.add_argument("--ks", default="1,16,128")
    parser.add_argument("--scales", default="small,medium,large")
    parser.add_argument("--problems", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS)
    parser.add_argument("--hetgat-rows", type=int, default=128)
    parser.add_argument("--heads", type=int, default=8)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    ks = [int(k) for k in args.ks.split(",")]
    hybridnet = get_policy("hybridnet", num_heads=args.heads).eval()
    hetgat = get_policy("hetgat", num_heads=args.heads).eval()
    lines = [
        f"Policy speed, best-of-K, {torch.get_num_threads()} torch threads, "
        f"{args.heads} heads, untrained weights. s/problem = seconds per problem per round.",
        "",
        "CPU = process CPU seconds (all threads), robust to other jobs on a shared machine.",
        "",
        "| scale | K | HybridNet problems x rounds | HybridNet schedules/s | HybridNet s/problem "
        "| HybridNet CPU s/problem | HetGAT problems x rounds | HetGAT schedules/s "
        "| HetGAT s/problem | HetGAT CPU s/problem | HetGAT / HybridNet (wall, CPU) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    with torch.inference_mode():
        for scale in args.scales.split(","):
            td = load_scale(scale, args.problems)
            p = td.batch_size[0]
            seconds(hybridnet, td[:2], 2, 1)  # warm-up
            seconds(hetgat, td[:2], 2, 1)
            for k in ks:
                t_h, c_h = seconds(hybridnet, td, k, args.rounds)
                q = max(1, min(p, args.hetgat_rows // k))
                t_g, c_g = seconds(hetgat, td[:q], k, 1)
                runs_h, runs_g = p * args.rounds, q
                wall_h, cpu_h, wall_g, cpu_g = (
                    t_h / runs_h,
                    c_h / runs_h,
                    t_g / runs_g,
                    c_g / runs_g,
                )
                add_row(
                    lines,
                    f"| {scale} | {k} | {p} x {args.rounds} | {runs_h * k / t_h:,.0f} "
                    f"| {wall_h:.4f} | {cpu_h:.4f} | {q} x 1 | {runs_g * k / t_g:,.0f} "
                    f"| {wall_g:.4f} | {cpu_g:.4f} "
                    f"| {wall_g / wall_h:.1f}x, {cpu_g / cpu_h:.1f}x |",
                )
        small = load_scale("small", args.problems)
        settings = RunSettings(rounds=args.rounds, seed=0)
        method = PolicyMethod(hybridnet, settings, decode="best_of_k", samples=16)
        wall, cpu = time.perf_counter(), time.process_time()
        run_method(method, small, settings, chunk_size=len(small), progress=False)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    lines += [
        "",
        f"Whole small test set through the environment: {small.batch_size[0]} problems x "
        f"{args.rounds} rounds x K = 16 in {wall:.1f} s wall, {cpu:.1f} s CPU (target < 20 s).",
    ]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
