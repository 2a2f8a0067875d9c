"""Arguments and helpers shared by the ``solve``, ``benchmark``, ``show`` and ``demo`` commands."""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

from tensordict import TensorDict

from hybridnet_rl.cli import UserError
from hybridnet_rl.constants import DEFAULT_ROUNDS, SEMANTICS
from hybridnet_rl.evaluation import RunResult, run_method
from hybridnet_rl.generator import PRESETS, get_generator
from hybridnet_rl.io import load_data
from hybridnet_rl.methods import build_method
from hybridnet_rl.policies import POLICIES
from hybridnet_rl.problem import problem_batch


def add_problem_arguments(parser: argparse.ArgumentParser, required: bool = True) -> None:
    source = parser.add_mutually_exclusive_group(required=required)
    source.add_argument(
        "--data",
        metavar="SPEC",
        help="paper:small, paper:medium (bundled sets), paper:SET/problem_NNNN, or a folder or "
        "problem_NNNN.txt file of the reference format",
    )
    source.add_argument(
        "--generate",
        metavar="SCALE:COUNT[:SEED]",
        help=f"generate COUNT problems of a preset ({', '.join(PRESETS)}), seed 0 by default",
    )
    parser.add_argument("--limit", type=int, default=None, help="use only the first N problems")


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--semantics", choices=SEMANTICS, default="exact")
    parser.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS)
    parser.add_argument("--stochastic", action="store_true", help="stochastic human durations")
    parser.add_argument(
        "--estimator-noise", action="store_true", help="noisy Learning Curve Estimator"
    )
    parser.add_argument("--samples", type=int, default=16, help="K of best-of-K for policies")
    parser.add_argument("--time-limit", type=float, default=None, help="CP-SAT seconds/problem")
    parser.add_argument("--workers", type=int, default=None, help="CP-SAT search workers")
    parser.add_argument("--checkpoint", default=None, help="policy checkpoint path or name")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")


def parse_generate(spec: str) -> tuple[str, int, int]:
    parts = spec.split(":")
    if len(parts) not in (2, 3) or parts[0] not in PRESETS:
        raise UserError(f"--generate wants SCALE:COUNT[:SEED] with SCALE in {list(PRESETS)}")
    try:
        count, seed = int(parts[1]), int(parts[2]) if len(parts) == 3 else 0
    except ValueError:
        raise UserError(f"--generate {spec!r}: COUNT and SEED must be integers") from None
    if count < 1:
        raise UserError(f"--generate {spec!r}: COUNT must be at least 1")
    return parts[0], count, seed


def load_problems(args: argparse.Namespace) -> tuple[TensorDict, list[str]]:
    """The problem batch and problem names selected by ``--data`` / ``--generate``."""
    if args.data is None and args.generate is None:
        raise UserError("one of --data or --generate is required")
    if args.data is not None:
        try:
            specs = load_data(args.data, limit=args.limit)
        except FileNotFoundError as err:
            raise UserError(f"--data {err}") from None
    else:
        scale, count, seed = parse_generate(args.generate)
        specs = get_generator(scale, seed=seed).sample(count)[: args.limit]
        for idx, spec in enumerate(specs, start=1):
            spec.name = f"{scale}_{seed}_{idx:04d}"
    if args.limit is not None and args.limit < 1:
        raise UserError("--limit must be at least 1")
    return problem_batch(specs), [s.name for s in specs]


def make_method(name: str, args: argparse.Namespace, warn_ignored: bool = True):
    if args.rounds < 1 or args.samples < 1:
        raise UserError("--rounds and --samples must be at least 1")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            return build_method(
                name,
                semantics=args.semantics,
                samples=args.samples,
                # In a multi-method run the checkpoint is meant for the policies among them.
                checkpoint=args.checkpoint if warn_ignored or name in POLICIES else None,
                seed=args.seed,
                warn_ignored=warn_ignored,
                time_limit=args.time_limit,
                num_workers=args.workers,
            )
    except (KeyError, ValueError) as err:
        raise UserError(err.args[0] if err.args else str(err)) from None


def run_from_args(method, problems: TensorDict, args: argparse.Namespace, name: str) -> RunResult:
    """:func:`~hybridnet_rl.evaluation.run_method` with the run settings of the command line."""
    return run_method(
        method,
        problems,
        name=name,
        rounds=args.rounds,
        semantics=args.semantics,
        stochastic=args.stochastic,
        estimator_noise=args.estimator_noise,
        seed=args.seed,
        progress=not args.no_progress,
    )


def write_json(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=1))
