"""Training steps per second of a recipe: the trainer of a git revision against the working tree.

Both run in the same invocation, alternating (``--repeats`` times each, in fresh processes), so
that load on the machine hits both alike; the table reports the median. The earlier revision
is unpacked with ``git archive`` into a temporary folder and imported from there.

Each run builds the trainer from the recipe's config (``build_trainer``), trains
``--warmup + --steps`` steps and times the last ``--steps`` between two step callbacks (the
validation and checkpoints at the end are not timed).

Usage::

    python benchmarks/trainer_speed.py --before <rev> --out benchmarks/results/trainer_speed.md
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: One timed run: prints ``{"steps_per_s": ...}``.
DRIVER = r"""
import json, sys, tempfile, time
from hybridnet_rl.trainers.build import build_trainer, compose_config
overrides, warmup, steps = json.loads(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
cfg = compose_config(overrides + [f"trainer.steps={warmup + steps}"])
stamps = {}
def stamp(trainer, step, values):
    if step in (warmup, warmup + steps):
        stamps[step] = time.perf_counter()
with tempfile.TemporaryDirectory() as out:
    trainer = build_trainer(cfg, out, callbacks=[stamp])
    trainer.fit()
if stamps:
    print(json.dumps({"steps_per_s": steps / (stamps[warmup + steps] - stamps[warmup])}))
"""


def unpack(rev: str, into: Path) -> Path:
    """The ``hybridnet_rl`` package of git revision ``rev``, unpacked under ``into``."""
    archive = into / "src.tar"
    subprocess.run(
        ["git", "-C", str(ROOT), "archive", "-o", str(archive), rev, "hybridnet_rl"], check=True
    )
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return into


def timed(src: Path, overrides: list[str], warmup: int, steps: int) -> float:
    """Steps per second of one fresh run importing ``hybridnet_rl`` from ``src``."""
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-c", DRIVER, json.dumps(overrides), str(warmup), str(steps)]
    out = subprocess.run(cmd, env=env, cwd=src, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"timed run failed:\n{out.stderr[-3000:]}")
    line = [x for x in out.stdout.splitlines() if x.startswith("{")][-1]
    return float(json.loads(line)["steps_per_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", required=True, help="git revision of the old trainer")
    parser.add_argument("--recipe", default="hybridnet-small-reinforce")
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    overrides = [
        f"experiment={args.recipe}",
        "logger=none",
        "trainer.progress=false",
        "trainer.val_every=0",
        "trainer.init_checkpoint=null",
        "trainer.validation.num_problems=2",
        "trainer.validation.optimum=false",
        "trainer.validation.gantt=false",
    ]
    rev = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", args.before],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        old_src = unpack(rev, Path(tmp))
        runs: dict[str, list[float]] = {"before": [], "after": []}
        for _ in range(args.repeats):
            runs["before"].append(timed(old_src, overrides, args.warmup, args.steps))
            runs["after"].append(timed(ROOT, overrides, args.warmup, args.steps))
            print({k: [round(x, 3) for x in v] for k, v in runs.items()}, flush=True)
    before, after = statistics.median(runs["before"]), statistics.median(runs["after"])
    ratios = [a / b for a, b in zip(runs["after"], runs["before"], strict=True)]
    lines = [
        f"# Training steps per second: `{args.recipe}`, before ({rev}) and after",
        "",
        f"Same invocation, alternating fresh processes, median of {args.repeats}; "
        f"{args.steps} steps timed after {args.warmup} warm-up steps; CPU, OMP_NUM_THREADS=1; "
        "a shared 2-core machine (other jobs running), so single runs vary.",
        "",
        "| trainer | steps/s (median) | runs |",
        "|---|---:|---|",
        f"| before (own loop, {rev}) | {before:.3f} | "
        f"{', '.join(f'{x:.3f}' for x in runs['before'])} |",
        f"| after (torchrl Trainer) | {after:.3f} | "
        f"{', '.join(f'{x:.3f}' for x in runs['after'])} |",
        "",
        f"after / before: {after / before:.3f} (ratio of medians); median of the "
        f"{args.repeats} paired ratios (each pair run back to back): "
        f"{statistics.median(ratios):.3f} ({', '.join(f'{r:.3f}' for r in ratios)})",
    ]
    text = "\n".join(lines)
    print("\n" + text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
