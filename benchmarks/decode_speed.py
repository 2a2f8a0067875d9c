"""Decode speed: one problem, best-of-K HybridNet, on one CPU thread, by task count.

Splits ``policy(td, decode="best_of_k", num_samples=K)`` into its three parts, each timed as the
median of ``--repeats`` runs: the encoder (STN shortest paths + HetGAT, once per problem), the
decoding of the ``K`` samples (``N`` steps of the shared decode loop) and the evaluator ranking
them; "total" is the whole call, timed on its own. Problems are
``get_generator("large", num_tasks=(N, N), seed=0)`` with its default team; the policy is
untrained with the paper's architecture (8 heads): the weights do not change the cost. Times are
process CPU time, robust to other jobs on a shared machine. ``--profile`` adds the operators
that dominate the decoding at the largest ``N``.

    python benchmarks/decode_speed.py [--sizes 25,50,100,200] [--k 16] [--out FILE] [--profile]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch
from _tables import add_row, emit

from hybridnet_rl.generator import get_generator
from hybridnet_rl.policies import get_policy
from hybridnet_rl.policies.decoding import best_of


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median process CPU milliseconds of ``fn`` (robust to other jobs on a shared machine;
    on one thread of an idle machine it equals the wall time)."""
    times = []
    for _ in range(repeats):
        tic = time.process_time()
        fn()
        times.append(time.process_time() - tic)
    return 1000 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="25,50,100,200")
    parser.add_argument("--k", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--heads", type=int, default=8)
    parser.add_argument("--profile", action="store_true", help="operator table at the largest N")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    policy = get_policy("hybridnet", num_heads=args.heads).eval()
    k = args.k
    lines = [
        f"Decode speed, HybridNet best-of-{k}, one problem, {torch.get_num_threads()} torch "
        f"thread, {args.heads} heads, untrained weights; median CPU ms of {args.repeats} runs.",
        "",
        "| N | encode | decode K samples | rank K samples | total | decode / step |",
        "|---|---|---|---|---|---|",
    ]
    sizes = [int(n) for n in args.sizes.split(",")]
    with torch.inference_mode():
        for n in sizes:
            td = get_generator("large", num_tasks=(n, n), seed=0)(1)
            obs = policy.observe(td)
            enc = policy.encode(obs)
            rows = {key: v.repeat_interleave(k, 0) for key, v in obs.items()}
            rows_enc = {key: v.repeat_interleave(k, 0) for key, v in enc.items()}
            gen = torch.Generator().manual_seed(0)
            decoded = policy.decode(rows, rows_enc, "sample", generator=gen)
            t_enc = median_ms(lambda obs=obs: policy.encode(obs), args.repeats)
            t_dec = median_ms(
                lambda r=rows, e=rows_enc, g=gen: policy.decode(r, e, "sample", generator=g),
                args.repeats,
            )
            t_rank = median_ms(lambda r=rows, d=decoded: best_of(r, d, k), args.repeats)
            t_all = median_ms(
                lambda td=td, g=gen: policy(td, decode="best_of_k", num_samples=k, generator=g),
                args.repeats,
            )
            add_row(
                lines,
                f"| {n} | {t_enc:.1f} | {t_dec:.1f} | {t_rank:.1f} | {t_all:.1f} "
                f"| {t_dec / n:.2f} |",
            )
        if args.profile:
            from torch.profiler import ProfilerActivity, profile

            with profile(activities=[ProfilerActivity.CPU]) as prof:
                policy.decode(rows, rows_enc, "sample", generator=gen)
            table = prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15)
            lines += ["", f"Operators of one decode at N = {sizes[-1]}, K = {k}:", "", table]
    emit(lines, args.out)


if __name__ == "__main__":
    main()
