"""Arguments and helpers shared by the ``solve``, ``benchmark``, ``show`` and ``demo`` commands."""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

from tensordict import TensorDict

from hybridnet_rl.cli import UserError
from hybridnet_rl.constants import DEFAULT_ROUNDS, SEMANTICS
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.evaluation import RunResult, run_method
from hybridnet_rl.generator import PRESETS, ProblemGenerator, get_generator, team_errors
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
    add_team_arguments(parser)


#: The team flags and the generator argument each sets.
_TEAM_FLAGS: dict[str, str] = {"tasks": "num_tasks", "robots": "num_robots", "humans": "num_humans"}


def add_team_arguments(parser: argparse.ArgumentParser) -> None:
    """``--tasks LO:HI``, ``--robots R``, ``--humans H``: override the preset's size and team."""
    group = parser.add_argument_group("team and size of generated problems (override the preset)")
    group.add_argument("--tasks", metavar="LO:HI", help="task count range, e.g. 90:110, or one N")
    group.add_argument("--robots", metavar="R", help="robots per problem")
    group.add_argument("--humans", metavar="H", help="humans per problem")


def _team_overrides(args: argparse.Namespace) -> dict[str, int | tuple[int, int]]:
    """The generator arguments the team flags give (flags left out keep the preset's)."""
    out: dict[str, int | tuple[int, int]] = {}
    for flag, key in _TEAM_FLAGS.items():
        text = getattr(args, flag)
        if text is None:
            continue
        parts = text.split(":") if flag == "tasks" else [text]
        try:
            values = [int(part) for part in parts]
        except ValueError:
            values = []
        if not 1 <= len(values) <= 2:
            wanted = "LO:HI or N (integers)" if flag == "tasks" else "an integer"
            raise UserError(f"--{flag} {text!r}: wants {wanted}")
        out[key] = (values[0], values[-1]) if flag == "tasks" else values[0]
    return out


def generator_from_args(
    args: argparse.Namespace, scale: str, seed: int, **options
) -> ProblemGenerator:
    """The generator of preset ``scale`` with the ``--tasks/--robots/--humans`` of ``args``.

    A bad task range or team ends in one line naming the flag; the rules are the generator's
    (:func:`~hybridnet_rl.generator.team_errors`).
    """
    team = {**PRESETS[scale], **_team_overrides(args)}
    errors = team_errors(team["num_tasks"], team["num_robots"], team["num_humans"])
    if errors:
        key, reason = next(iter(errors.items()))
        flag = next((f for f, k in _TEAM_FLAGS.items() if k == key), None)
        if flag is None:  # the team as a whole
            shown = f"{team['num_robots']} robots + {team['num_humans']} humans"
        else:
            shown = f"--{flag} {getattr(args, flag)}"
        raise UserError(f"{shown}: {reason}")
    return get_generator(scale, seed=seed, **team, **options)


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
        given = [f"--{flag}" for flag in _TEAM_FLAGS if getattr(args, flag) is not None]
        if given:
            raise UserError(f"{', '.join(given)}: only for --generate, not --data")
        try:
            specs = load_data(args.data, limit=args.limit)
        except FileNotFoundError as err:
            raise UserError(f"--data {err}") from None
        args._source = str(args.data)
    else:
        scale, count, seed = parse_generate(args.generate)
        generator = generator_from_args(args, scale, seed)
        specs = generator.sample(count)[: args.limit]
        for idx, spec in enumerate(specs, start=1):
            spec.name = f"{generator.label}_{seed}_{idx:04d}"
        args._source = f"generated {args.generate} ({generator.describe()})"
    if args.limit is not None and args.limit < 1:
        raise UserError("--limit must be at least 1")
    return problem_batch(specs), [s.name for s in specs]


def run_settings(args: argparse.Namespace) -> RunSettings:
    """The :class:`~hybridnet_rl.envs.RunSettings` of the command line (build it once)."""
    if args.rounds < 1:
        raise UserError(f"--rounds must be at least 1, got {args.rounds}")
    try:
        return RunSettings(
            rounds=args.rounds,
            semantics=args.semantics,
            stochastic=args.stochastic,
            estimator_noise=args.estimator_noise,
            seed=args.seed,
        )
    except ValueError as err:
        raise UserError(str(err)) from None


def make_method(
    name: str, args: argparse.Namespace, settings: RunSettings, warn_ignored: bool = True
):
    """The method ``name`` for runs under ``settings``, with the command line's options."""
    if args.samples < 1:
        raise UserError(f"--samples must be at least 1, got {args.samples}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            return build_method(
                name,
                settings,
                samples=args.samples,
                # In a multi-method run the checkpoint is meant for the policies among them.
                checkpoint=args.checkpoint if warn_ignored or name in POLICIES else None,
                warn_ignored=warn_ignored,
                time_limit=args.time_limit,
                num_workers=args.workers,
            )
    except (KeyError, ValueError) as err:
        raise UserError(err.args[0] if err.args else str(err)) from None


def run_from_args(
    method, problems: TensorDict, settings: RunSettings, args: argparse.Namespace, name: str
) -> RunResult:
    """:func:`~hybridnet_rl.evaluation.run_method` with the command line's progress option."""
    return run_method(method, problems, settings, name=name, progress=not args.no_progress)


def write_json(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=1))
