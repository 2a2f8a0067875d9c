"""Evaluator and environment throughput and peak memory, per semantics and scale.

Two tables:

* **Throughput** at batch 4096 (``--batch``), including the speed-up over the straightforward
  Floyd–Warshall STN checker from the tests (``tests/stn_oracle.py``), measured in the same run
  on a subset.
* **Scaling to XXL** at batch 256 (``--scaling-batch``): schedules per second and peak memory of
  the evaluator (both semantics), the environment's step (one round of a random schedule,
  evaluation and learning update included) and the training environment's reset (drawing fresh
  problems from the generator), on every preset from small to xxl. Each measurement runs in its
  own process, and Linux's peak-RSS counter is reset once the batch is loaded, so the peak is
  the call's own: the table gives its growth over the process with the batch in memory.

    python benchmarks/evaluator_speed.py [--batch 4096] [--repeats 3] [--out FILE]
    python benchmarks/evaluator_speed.py --tables scaling --scaling-batch 256
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import torch
from _tables import add_row, emit

from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
from hybridnet_rl.problem.generator import PRESETS, get_generator
from hybridnet_rl.problem.schedule import evaluate_schedule
from hybridnet_rl.problem.spec import problem_spec

#: Scales of the throughput table (the oracle gets slow beyond xl).
THROUGHPUT_SCALES: tuple[str, ...] = ("small", "medium", "large", "xl")
#: glibc returns every allocation above 64 KiB to the system when freed, so resident memory
#: follows the live tensors and its peak is the call's peak (the default threshold adapts and
#: keeps freed blocks resident).
CHILD_ENV = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "65536"}
#: What the scaling table measures, each in a fresh process.
COMPONENTS: tuple[str, ...] = ("exact", "reference", "env step", "env reset")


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


def best_time(fn, repeats: int, min_total: float = 0.0) -> float:
    """Fastest of at least ``repeats`` calls, and of enough calls to fill ``min_total`` seconds
    (short calls on a shared CPU are often preempted; the fastest is the undisturbed one)."""
    times = []
    while len(times) < repeats or sum(times) < min_total:
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def throughput_table(args) -> list[str]:
    check = load_oracle()
    lines = [
        f"Evaluator throughput, batch {args.batch}, {torch.get_num_threads()} torch threads "
        f"(best of {args.repeats}).",
        "",
        "| scale | semantics | schedules/s | oracle schedules/s | speed-up |",
        "|---|---|---|---|---|",
    ]
    for scale in [s for s in THROUGHPUT_SCALES if s in args.scales.split(",")]:
        td = get_generator(scale, seed=0)(args.batch)
        action = random_actions(td, seed=1)
        specs = [problem_spec(td, i) for i in range(args.oracle_count)]
        pairs = [[tuple(map(int, row)) for row in a if row[0] >= 0] for a in action.tolist()]
        for semantics in ("exact", "reference"):
            seconds = best_time(partial(evaluate_schedule, td, action, semantics), args.repeats)
            rate = args.batch / seconds
            oracle_n = args.oracle_count if semantics == "exact" or scale != "xl" else 4
            run = partial(run_oracle, check, specs[:oracle_n], pairs, semantics)
            oracle = oracle_n / best_time(run, 1)
            add_row(
                lines,
                f"| {scale} | {semantics} | {rate:,.0f} | {oracle:,.1f} | {rate / oracle:,.0f}x |",
            )
    return lines


def _status_mb(key: str) -> float:
    """``VmRSS`` (resident now) or ``VmHWM`` (peak resident) of this process, in MiB."""
    text = Path("/proc/self/status").read_text()
    return int(re.search(rf"{key}:\s+(\d+)", text).group(1)) / 1024


def child(scale: str, component: str, batch_file: Path, repeats: int) -> dict:
    """One measurement in this (fresh) process: seconds per call and peak memory growth."""
    td = torch.load(batch_file, weights_only=False)
    b = td.batch_size[0]
    action = random_actions(td, seed=1)
    if component in ("exact", "reference"):
        fn = partial(evaluate_schedule, td, action, component)
    elif component == "env step":
        env = MultiRoundSchedulingEnv(problems=td, batch_size=b, settings=RunSettings(seed=0))
        obs = env.reset()
        obs["action"] = action

        def fn():
            env.step(obs.clone())

    else:  # env reset: the training env draws fresh problems every reset
        settings = RunSettings(seed=0)
        env = MultiRoundSchedulingEnv(
            generator=get_generator(scale), batch_size=b, settings=settings
        )
        fn = env.reset
    base = _status_mb("VmRSS")
    # Linux resets the peak (VmHWM) to the current resident size: loading is not counted.
    Path("/proc/self/clear_refs").write_text("5")
    fn()  # warm-up (first-call costs), within the measured peak
    seconds = best_time(fn, repeats, min_total=1.0)
    growth = _status_mb("VmHWM") - base
    return {"seconds": seconds, "rate": b / seconds, "peak_mb": growth}


def scaling_table(args) -> list[str]:
    b = args.scaling_batch
    lines = [
        f"Scaling to XXL, batch {b}, {args.threads} torch thread(s), fastest of at least "
        f"{args.scaling_repeats} calls (and of 1 s of calls): schedules (or fresh problems, for "
        "reset) per second, and the "
        "peak resident-memory growth of the call over a process that already holds the batch.",
        "`us/sched.` is microseconds per schedule; `x large` its ratio to the large scale's.",
        "",
        "| scale | tasks (max) | agents | component | schedules/s | us/sched. | x large "
        "| peak MB |",
        "|---|---|---|---|---|---|---|---|",
    ]
    per_schedule: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for scale in [s for s in PRESETS if s in args.scaling_scales.split(",")]:
            gen = get_generator(scale, seed=0)
            batch_file = Path(tmp) / f"{scale}.pt"
            torch.save(gen(b), batch_file)
            for component in [c for c in COMPONENTS if c in args.scaling_components.split(",")]:
                cmd = [sys.executable, __file__, "--child", scale, component, str(batch_file)]
                cmd += ["--repeats", str(args.scaling_repeats), "--threads", str(args.threads)]
                out = subprocess.run(
                    cmd, check=True, capture_output=True, text=True, env=CHILD_ENV
                ).stdout
                res = json.loads(out.strip().splitlines()[-1])
                us = 1e6 * res["seconds"] / b
                if scale == "large":
                    per_schedule[component] = us
                ratio = us / per_schedule[component] if component in per_schedule else None
                add_row(
                    lines,
                    f"| {scale} | {gen.max_tasks} | {gen.num_agents} | {component} "
                    f"| {res['rate']:,.0f} | {us:,.0f} | "
                    f"{'-' if ratio is None else f'{ratio:,.1f}'} | {res['peak_mb']:,.0f} |",
                )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tables", default="throughput,scaling", help="which tables to write")
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--oracle-count", type=int, default=64)
    parser.add_argument("--scales", default=",".join(THROUGHPUT_SCALES), help="throughput table")
    parser.add_argument("--scaling-batch", type=int, default=256)
    parser.add_argument("--scaling-repeats", type=int, default=3)
    parser.add_argument("--scaling-scales", default=",".join(PRESETS), help="scaling table")
    parser.add_argument(
        "--scaling-components", default=",".join(COMPONENTS), help="scaling table: subset"
    )
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument(
        "--child", nargs=3, metavar=("SCALE", "COMPONENT", "FILE"), help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.child:
        scale, component, batch_file = args.child
        print(json.dumps(child(scale, component, Path(batch_file), args.repeats)))
        return
    lines: list[str] = []
    tables = args.tables.split(",")
    if "throughput" in tables:
        lines += throughput_table(args)
    if "scaling" in tables:
        lines += ([""] if lines else []) + scaling_table(args)
    emit(lines, args.out)


if __name__ == "__main__":
    main()
