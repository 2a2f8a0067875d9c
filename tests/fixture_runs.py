"""Recorded behaviour of every solver and shipped checkpoint on a few small fixed problems.

:func:`record` runs each case and returns what it produced, without run times: the results JSON
of ``hybridnet-rl solve`` / ``benchmark`` (schedules, statuses, makespans, bounds, summaries) and,
per shipped checkpoint, the sampled and greedy schedules with their log-probabilities.
``tests/data/fixtures.json`` holds the output of the commit it was recorded at;
``tests/test_fixtures.py`` compares a fresh run with it exactly (JSON floats round-trip, so equal
text means bitwise equal values). Re-record only for an intended change of behaviour::

    PYTHONPATH=. python -m tests.fixture_runs --write
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch

FIXTURE_FILE = Path(__file__).resolve().parent / "data" / "fixtures.json"

#: Problem sources: a preset and a mixture draw, and the first problems of a paper test set.
SOURCES: dict[str, list[str]] = {
    "small": ["--generate", "small:3:5"],
    "mix": ["--generate", "mix:2:3", "--tasks", "6:12"],
    "paper": ["--data", "paper:small", "--limit", "2"],
}
#: Solver -> extra flags (limits that make the run independent of the machine's speed).
SOLVERS: dict[str, list[str]] = {
    "edf": [],
    "edf-reference": [],
    "genetic": [],
    "random": [],
    "cpsat": ["--time-limit", "20", "--workers", "1"],
    "cpsat-edf": ["--time-limit", "20", "--workers", "1"],
    "hybridnet-search": ["--time-limit", "20", "--samples", "4", "--checkpoint", "hybridnet-small"],
}
#: Run settings: the default (exact, 4 rounds) and the reference semantics (1 round).
SETTINGS: dict[str, list[str]] = {
    "exact": ["--rounds", "2"],
    "reference": ["--semantics", "reference"],
    "stochastic": ["--rounds", "2", "--stochastic", "--estimator-noise", "--seed", "3"],
}
#: Keys that hold wall-clock times (dropped: they differ from run to run).
TIME_KEYS = ("runtime_s", "runtime_per_problem_s", "out")


def _cli(argv: list[str]) -> dict:
    from hybridnet_rl.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        code = main(["--threads", "1", *argv, "--out", str(out), "--no-progress"])
        if code != 0:
            raise RuntimeError(f"{argv} exited {code}")
        return _drop_times(json.loads(out.read_text()))


def _drop_times(value):
    if isinstance(value, dict):
        return {k: _drop_times(v) for k, v in value.items() if k not in TIME_KEYS}
    if isinstance(value, list):
        return [_drop_times(v) for v in value]
    return value


def solver_cases() -> dict[str, list[str]]:
    """Case name -> ``solve`` command line, every solver under every setting and source."""
    cases = {}
    for solver, flags in SOLVERS.items():
        for setting, setting_flags in SETTINGS.items():
            sources = ["paper"] if setting == "stochastic" else list(SOURCES)
            for source in sources:
                argv = ["solve", "--method", solver, *SOURCES[source], *setting_flags, *flags]
                cases[f"solve/{solver}/{setting}/{source}"] = argv
    return cases


def policy_cases() -> dict[str, list[str]]:
    """Case name -> ``solve`` command line, best-of-K with every shipped checkpoint."""
    from hybridnet_rl.checkpoints import load_policy, resolve_checkpoint, shipped_checkpoints

    cases = {}
    for name in shipped_checkpoints():
        policy = load_policy(resolve_checkpoint(name)).name
        for setting in ("exact", "reference"):
            argv = ["solve", "--method", policy, "--checkpoint", name, *SOURCES["paper"]]
            cases[f"solve/{name}/{setting}/paper"] = [*argv, *SETTINGS[setting], "--samples", "4"]
    return cases


def benchmark_case() -> list[str]:
    """A ``benchmark`` run: several methods, CP-SAT's ceiling and the gaps to its optimum."""
    return [
        "benchmark", "--methods", "edf,genetic,hybridnet", "--checkpoint", "hybridnet-small",
        *SOURCES["small"], "--rounds", "2", "--samples", "4", "--time-limit", "20",
        "--workers", "1",
    ]  # fmt: skip


def _benchmark() -> dict:
    from hybridnet_rl.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        argv = ["--threads", "1", *benchmark_case(), "--out", tmp, "--no-progress"]
        if main(argv) != 0:
            raise RuntimeError(f"{argv} failed")
        found = sorted(Path(tmp).glob("*.json"))
        return {p.name: _drop_times(json.loads(p.read_text())) for p in found}


def decode_records() -> dict[str, dict]:
    """Per shipped checkpoint: sampled (seeded) and greedy schedules and log-probabilities on the
    small generated problems, round 0, exact semantics."""
    from hybridnet_rl.checkpoints import load_policy, resolve_checkpoint, shipped_checkpoints
    from hybridnet_rl.envs import MultiRoundSchedulingEnv, RunSettings
    from hybridnet_rl.problem.generator import get_generator
    from hybridnet_rl.problem.spec import problem_batch

    specs = get_generator("small", seed=5).sample(3)
    env = MultiRoundSchedulingEnv(problems=problem_batch(specs), settings=RunSettings(seed=0))
    out = {}
    for name in shipped_checkpoints():
        policy = load_policy(resolve_checkpoint(name)).eval()
        entry = {}
        for decode in ("sample", "greedy"):
            generator = torch.Generator().manual_seed(7)
            with torch.no_grad():
                td = policy(env.reset(), decode=decode, generator=generator)
            entry[decode] = {
                "action": td["action"].tolist(),
                "sample_log_prob": td["sample_log_prob"].tolist(),
            }
        out[name] = entry
    return out


def record(only: str | None = None) -> dict:
    """Run every case (those whose name starts with ``only``, when given)."""
    torch.set_num_threads(1)
    cases = {**solver_cases(), **policy_cases()}
    chosen = {name: argv for name, argv in cases.items() if only is None or name.startswith(only)}
    out = {name: _cli(argv) for name, argv in chosen.items()}
    if only is None or "benchmark".startswith(only):
        out["benchmark"] = _benchmark()
    if only is None or "decode".startswith(only):
        out["decode"] = decode_records()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"write {FIXTURE_FILE}")
    args = parser.parse_args()
    data = record()
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    if args.write:
        FIXTURE_FILE.write_text(text + "\n")
    print(f"{len(data)} cases, {len(text)} characters")


if __name__ == "__main__":
    main()
