"""Decode speed: one problem, best-of-K HybridNet, on one CPU thread, by task count.

Splits ``policy(td, decode="best_of_k", num_samples=K)`` into its three parts, each timed as the
median of ``--repeats`` runs: the encoder (STN shortest paths + HetGAT, once per problem), the
decoding of the ``K`` samples (``N`` steps of the shared decode loop) and the evaluator ranking
them; "total" is the whole call, timed on its own. Problems are
``get_generator("large", num_tasks=(N, N), seed=0)`` with its default team. Five policies, all
untrained (the weights do not change the cost; :data:`POLICIES`): ``plain`` (the paper's
network, 8 heads, and the default options), ``scale-invariant`` (the same with the
deadline-aware mask and the scale-invariant features, as ``experiment=hybridnet-imitation``
trains it), ``generalist-mix`` (``hybridnet-mix``'s network: 4 heads, the wider decoder and
the deadline-aware mask), ``generalist-dynamic`` (``hybridnet-dynamic``'s: the same with the
dynamic features) and ``generalist`` (the shipped generalist's: with the assignment features
too). The exponent is the least-squares slope of
log(time) against log(N) over the sizes. Times are process CPU time, robust to other jobs on a
shared machine; the load average is printed with the table.

``--baseline DIR`` also times the package found in ``DIR`` (a checkout of another commit), in
the same way and the same run: every (policy, N) is measured in a fresh process per tree, the
trees taking turns, so that both see the same load. ``--profile`` adds the operators that
dominate one decode at the largest ``N``.

    python benchmarks/decode_speed.py [--sizes 25,50,100,200] [--k 16] [--repeats 7]
        [--baseline DIR] [--profile] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
from _tables import add_row, emit

GENERALIST_NET: dict = {
    "num_heads": 4,
    "lstm_dim": 64,
    "selector_hidden": 128,
    "deadline_mask": True,
}
POLICIES: dict[str, dict] = {
    "plain": {},
    "scale-invariant": {"deadline_mask": True, "scale_invariant": True},
    # the shipped generalist's network: hybridnet-medium-greedy-rollout's wider decoder, then
    # with the dynamic features (hybridnet-mix has none, hybridnet-dynamic has them), then with
    # the assignment features too (hybridnet)
    "generalist-mix": GENERALIST_NET,
    "generalist-dynamic": {**GENERALIST_NET, "dynamic_features": True},
    "generalist": {**GENERALIST_NET, "dynamic_features": True, "assignment_features": True},
}
PARTS = ("encode", "decode", "rank", "total")


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median process CPU milliseconds of ``fn`` (robust to other jobs on a shared machine;
    on one thread of an idle machine it equals the wall time)."""
    times = []
    for _ in range(repeats):
        tic = time.process_time()
        fn()
        times.append(time.process_time() - tic)
    return 1000 * statistics.median(times)


def setup(name: str, n: int, k: int, heads: int):
    """The policy, the problem and its ``K`` decode rows."""
    from hybridnet_rl.policies import get_policy
    from hybridnet_rl.problem.generator import get_generator

    torch.manual_seed(0)
    with torch.inference_mode(False):  # as a loaded checkpoint's, parameters made outside
        policy = get_policy("hybridnet", **{"num_heads": heads, **POLICIES[name]}).eval()
    td = get_generator("large", num_tasks=(n, n), seed=0)(1)
    obs = policy.observe(td)
    enc = policy.encode(obs)
    rows = {key: v.repeat_interleave(k, 0) for key, v in obs.items()}
    rows_enc = {key: v.repeat_interleave(k, 0) for key, v in enc.items()}
    return policy, td, obs, rows, rows_enc


def measure(name: str, n: int, k: int, heads: int, repeats: int) -> dict[str, float]:
    """Median CPU ms of each part for one policy and task count, in this process."""
    from hybridnet_rl.policies.decoding import best_of

    torch.set_num_threads(1)
    with torch.inference_mode():
        policy, td, obs, rows, rows_enc = setup(name, n, k, heads)
        gen = torch.Generator().manual_seed(0)
        decoded = policy.decode(rows, rows_enc, "sample", generator=gen)
        return {
            "encode": median_ms(lambda: policy.encode(obs), repeats),
            "decode": median_ms(
                lambda: policy.decode(rows, rows_enc, "sample", generator=gen), repeats
            ),
            "rank": median_ms(lambda: best_of(rows, decoded, k), repeats),
            "total": median_ms(
                lambda: policy(td, decode="best_of_k", num_samples=k, generator=gen), repeats
            ),
        }


def profile_decode(name: str, n: int, k: int, heads: int) -> str:
    """The operators that take most of one decode, as the profiler's table."""
    from torch.profiler import ProfilerActivity, profile

    torch.set_num_threads(1)
    with torch.inference_mode():
        policy, _, _, rows, rows_enc = setup(name, n, k, heads)
        gen = torch.Generator().manual_seed(0)
        policy.decode(rows, rows_enc, "sample", generator=gen)
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            policy.decode(rows, rows_enc, "sample", generator=gen)
    return prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15)


def in_process(tree: Path, name: str, n: int, args: argparse.Namespace, profile: bool = False):
    """:func:`measure` (or :func:`profile_decode`) in a fresh Python whose ``hybridnet_rl`` is
    the one in ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, __file__, "--worker", name, str(n), "--k", str(args.k)]
    cmd += ["--heads", str(args.heads), "--repeats", str(args.repeats)]
    run = subprocess.run(
        [*cmd, *(["--profile"] if profile else [])], env=env, capture_output=True, text=True
    )
    if run.returncode:
        raise RuntimeError(f"measuring {name} at N = {n} in {tree} failed:\n{run.stderr}")
    out = run.stdout.strip()
    return out if profile else json.loads(out.splitlines()[-1])


def exponent(sizes: list[int], times: list[float]) -> float:
    """Least-squares slope of log(time) against log(N)."""
    xs, ys = [math.log(n) for n in sizes], [math.log(t) for t in times]
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum(
        (x - mx) ** 2 for x in xs
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="25,50,100,200")
    parser.add_argument("--k", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--heads", type=int, default=8)
    parser.add_argument("--baseline", type=Path, default=None, help="checkout to compare with")
    parser.add_argument("--profile", action="store_true", help="operator table at the largest N")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--worker", nargs=2, metavar=("POLICY", "N"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        name, n = args.worker
        if args.profile:
            print(profile_decode(name, int(n), args.k, args.heads))
        else:
            print(json.dumps(measure(name, int(n), args.k, args.heads, args.repeats)))
        return
    here = Path(__file__).resolve().parents[1]
    sizes = [int(n) for n in args.sizes.split(",")]
    k = args.k
    load = os.getloadavg()
    lines = [
        f"Decode speed, HybridNet best-of-{k}, one problem, 1 torch thread, {args.heads} heads, "
        f"untrained weights; median CPU ms of {args.repeats} runs, each (policy, N) in a fresh "
        f"process. Load average at the start: {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} "
        f"(1 / 5 / 15 min) on {os.cpu_count()} CPUs.",
    ]
    trees = {"after": here} if args.baseline is None else {"before": args.baseline, "after": here}
    results: dict[tuple[str, str], dict[int, dict[str, float]]] = {}
    for name in POLICIES:
        head = "| N | " + " | ".join(PARTS) + " | decode / step |"
        if args.baseline is not None:
            head += " total before | after / before |"
        lines += ["", f"Policy `{name}` {POLICIES[name] or '(defaults)'}:", "", head]
        lines.append("|" + "---|" * (head.count("|") - 1))
        for n in sizes:
            for tree_name, tree in trees.items():
                results.setdefault((name, tree_name), {})[n] = in_process(tree, name, n, args)
            t = results[name, "after"][n]
            row = (
                f"| {n} | "
                + " | ".join(f"{t[p]:.1f}" for p in PARTS)
                + f" | {t['decode'] / n:.2f} |"
            )
            if args.baseline is not None:
                before = results[name, "before"][n]["total"]
                row += f" {before:.1f} | {t['total'] / before:.2f} |"
            add_row(lines, row)
        for tree_name in trees if len(sizes) > 1 else ():
            per = results[name, tree_name]
            fits = ", ".join(
                f"{p} {exponent(sizes, [per[n][p] for n in sizes]):.2f}" for p in PARTS
            )
            lines += ["", f"Exponent in N ({tree_name}): {fits}."]
    load = os.getloadavg()
    lines += ["", f"Load average at the end: {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}."]
    if args.profile:
        lines += ["", f"Operators of one `plain` decode at N = {sizes[-1]}, K = {k}:", ""]
        lines.append(in_process(here, "plain", sizes[-1], args, profile=True))
    emit(lines, args.out)


if __name__ == "__main__":
    main()
