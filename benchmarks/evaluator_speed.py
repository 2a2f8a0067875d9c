"""Evaluator throughput: schedules per second, per semantics and scale, at batch 4096.

Prints a markdown table, including the speed-up over the straightforward Floyd–Warshall STN
checker from the tests (``tests/stn_oracle.py``), measured in the same run on a subset.

    python benchmarks/evaluator_speed.py [--batch 4096] [--repeats 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from functools import partial
from pathlib import Path

import torch
from _tables import add_row, emit

from hybridnet_rl.generator import get_generator
from hybridnet_rl.problem import problem_spec
from hybridnet_rl.schedule import evaluate_schedule

SCALES = {
    "small": {},
    "medium": {},
    "large": {},
    "xl (100 tasks, 8 agents)": {"num_tasks": (100, 100), "num_robots": 4, "num_humans": 4},
}


def random_actions(td, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    b, n = td["task_mask"].shape
    m = td["agent_mask"].shape[-1]
    keys = torch.rand(b, n, generator=g).masked_fill(~td["task_mask"], 2.0)
    order = keys.argsort(-1)
    agents = torch.randint(0, m, (b, n), generator=g)
    valid = torch.arange(n) < td["task_mask"].sum(-1, keepdim=True)
    return torch.stack([torch.where(valid, order, -1), torch.where(valid, agents, -1)], -1)


def load_oracle():
    """``check`` of the test suite's straightforward STN checker, loaded from its file (the
    tests are not part of the installed package)."""
    path = Path(__file__).resolve().parents[1] / "tests" / "stn_oracle.py"
    spec = importlib.util.spec_from_file_location("stn_oracle", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module.check


def run_oracle(check, specs, pairs, semantics: str) -> None:
    for spec, p in zip(specs, pairs, strict=False):
        check(spec, p, semantics)


def best_rate(fn, count: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return count / min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--oracle-count", type=int, default=64)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--scales", default=",".join(SCALES), help="comma-separated subset")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    check = load_oracle()
    torch.manual_seed(0)
    lines = [
        f"Evaluator throughput, batch {args.batch}, {torch.get_num_threads()} torch threads "
        f"(best of {args.repeats}).",
        "",
        "| scale | semantics | schedules/s | oracle schedules/s | speed-up |",
        "|---|---|---|---|---|",
    ]
    chosen = [s for s in SCALES if s.split()[0] in args.scales.split(",")]
    for scale in chosen:
        overrides = SCALES[scale]
        preset = "large" if overrides else scale
        td = get_generator(preset, seed=0, **overrides)(args.batch)
        action = random_actions(td, seed=1)
        specs = [problem_spec(td, i) for i in range(args.oracle_count)]
        pairs = [[tuple(map(int, row)) for row in a if row[0] >= 0] for a in action.tolist()]
        for semantics in ("exact", "reference"):
            rate = best_rate(
                partial(evaluate_schedule, td, action, semantics), args.batch, args.repeats
            )
            oracle_n = args.oracle_count if semantics == "exact" or "xl" not in scale else 4
            run = partial(run_oracle, check, specs[:oracle_n], pairs, semantics)
            oracle = best_rate(run, oracle_n, 1)
            add_row(
                lines,
                f"| {scale} | {semantics} | {rate:,.0f} | {oracle:,.1f} | {rate / oracle:,.0f}x |",
            )
    emit(lines, args.out)


if __name__ == "__main__":
    main()
